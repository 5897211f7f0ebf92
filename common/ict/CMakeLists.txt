facerig_library(facerig_ict
  SOURCES ict_model.cc
  DEPS facerig_fs Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
target_compile_definitions(facerig_ict PRIVATE FACERIG_SHARED_DIR_DEFAULT="${FACERIG_SHARED_DIR}")
