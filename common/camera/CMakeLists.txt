facerig_library(facerig_camera
  SOURCES camera_model.cc rig_io.cc
  DEPS facerig_fs Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
