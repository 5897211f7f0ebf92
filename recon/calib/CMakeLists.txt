facerig_library(facerig_recon_calib
  SOURCES sparse_model.cc camera_check.cc rig_calibration.cc intrinsics.cc
  DEPS facerig_recon_mvs facerig_recon_register facerig_camera facerig_rig facerig_jpeg facerig_fs facerig_base facerig_session facerig_db facerig_image facerig_opencv
       Ceres::ceres nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt)

facerig_test(camera_check_test SOURCES camera_check_test.cc DEPS facerig_recon_calib facerig_config facerig_rig LABEL unit)
