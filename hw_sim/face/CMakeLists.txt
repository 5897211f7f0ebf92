facerig_library(facerig_hw_sim_face
  SOURCES subject.cc detail.cc dense_mesh.cc albedo.cc anatomy.cc skin.cc
  DEPS facerig_ict facerig_protocol facerig_config facerig_fs Eigen3::Eigen)
facerig_test(face_test SOURCES face_test.cc DEPS facerig_hw_sim_face LABEL unit TIMEOUT 300)
