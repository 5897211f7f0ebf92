facerig_library(facerig_recon_detect
  SOURCES gray_image.cc face_landmarker.cc landmark_trainer.cc
  DEPS facerig_camera facerig_image facerig_fs dlib::dlib Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
facerig_test(detect_test SOURCES detect_test.cc
  DEPS facerig_recon_detect facerig_recon_testing facerig_hw_sim_render LABEL unit TIMEOUT 600 COST 120)
if(FACERIG_BUILD_TESTS)
  # The landmark model the tests use: trained once per build tree on renders of other subjects
  # (deploy/train-sim-landmarks.sh); tests that need it name the fixture. The highest COST, so that a
  # fresh tree's ctest -j starts it first and its three dependents are not left for the end.
  add_test(NAME landmark_model
    COMMAND sh ${CMAKE_SOURCE_DIR}/deploy/train-sim-landmarks.sh ${CMAKE_BINARY_DIR} ${CMAKE_BINARY_DIR}/landmark_model)
  set_tests_properties(landmark_model PROPERTIES FIXTURES_SETUP landmark_model LABELS integration TIMEOUT 1200 COST 1000
    ENVIRONMENT "${FACERIG_TEST_ENVIRONMENT}")
  set_tests_properties(detect_test PROPERTIES FIXTURES_REQUIRED landmark_model)
endif()
