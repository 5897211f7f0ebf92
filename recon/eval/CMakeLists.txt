facerig_library(facerig_recon_eval
  SOURCES truth_error.cc session_truth.cc scan_error.cc
  DEPS facerig_recon_template facerig_recon_geom facerig_recon_mesh facerig_camera facerig_session facerig_base nlohmann_json::nlohmann_json fmt::fmt)
facerig_test(truth_error_test SOURCES truth_error_test.cc DEPS facerig_recon_eval facerig_recon_testing_skin)
