facerig_library(facerig_recon_scan
  SOURCES degrade.cc despike.cc
  DEPS facerig_recon_mesh facerig_recon_geom)
facerig_test(degrade_test SOURCES degrade_test.cc DEPS facerig_recon_scan)
facerig_test(despike_test SOURCES despike_test.cc DEPS facerig_recon_scan facerig_recon_testing)
