facerig_library(facerig_camera
  SOURCES camera_model.cc rig_io.cc photo.cc rig_design.cc
  DEPS facerig_rig facerig_fs facerig_image Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
