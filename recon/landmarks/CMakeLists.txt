facerig_library(facerig_recon_landmarks
  SOURCES landmark_file.cc
  DEPS facerig_recon_mesh facerig_fs nlohmann_json::nlohmann_json fmt::fmt)
facerig_test(landmark_file_test SOURCES landmark_file_test.cc DEPS facerig_recon_landmarks)
