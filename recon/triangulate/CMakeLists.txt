facerig_library(facerig_recon_triangulate
  SOURCES triangulate.cc auto_landmarks.cc
  DEPS facerig_recon_detect facerig_recon_geom facerig_camera Eigen3::Eigen nlohmann_json::nlohmann_json fmt::fmt)
facerig_test(triangulate_test SOURCES triangulate_test.cc
  DEPS facerig_recon_triangulate facerig_recon_register facerig_recon_report facerig_recon_testing facerig_recon_eval facerig_hw_sim_render LABEL unit TIMEOUT 900 COST 200)
if(TARGET triangulate_test)
  set_tests_properties(triangulate_test PROPERTIES FIXTURES_REQUIRED landmark_model)
endif()
