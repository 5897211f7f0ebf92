facerig_library(facerig_hw_sim_face
  SOURCES ict_model.cc subject.cc detail.cc dense_mesh.cc albedo.cc
  DEPS facerig_config facerig_fs Eigen3::Eigen)
target_compile_definitions(facerig_hw_sim_face PRIVATE FACERIG_SHARED_DIR_DEFAULT="${FACERIG_SHARED_DIR}")
facerig_test(face_test SOURCES face_test.cc DEPS facerig_hw_sim_face LABEL unit TIMEOUT 300)
