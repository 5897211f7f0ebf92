facerig_library(facerig_recon_template
  SOURCES template.cc
  DEPS facerig_recon_mesh facerig_ict facerig_base)
facerig_test(template_test SOURCES template_test.cc DEPS facerig_recon_template facerig_recon_geom)
