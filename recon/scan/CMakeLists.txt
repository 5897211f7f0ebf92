facerig_library(facerig_recon_scan
  SOURCES degrade.cc
  DEPS facerig_recon_mesh facerig_recon_geom)
facerig_test(degrade_test SOURCES degrade_test.cc DEPS facerig_recon_scan)
