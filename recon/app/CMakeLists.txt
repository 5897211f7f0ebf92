facerig_library(facerig_recon_app
  SOURCES commands.cc model_commands.cc calibrate_command.cc
  DEPS facerig_recon_register facerig_recon_dpmap facerig_recon_texture facerig_recon_report facerig_recon_landmarks
       facerig_recon_detect facerig_recon_triangulate facerig_recon_scan facerig_recon_eval facerig_recon_mvs
       facerig_recon_calib facerig_recon_session facerig_recon_rig facerig_recon_bilinear facerig_recon_export facerig_camera facerig_protocol facerig_session)
target_compile_definitions(facerig_recon_app PRIVATE FACERIG_CONFIG_DIR="${CMAKE_SOURCE_DIR}/config")
add_executable(recon main.cc)
target_link_libraries(recon PRIVATE facerig_recon_app CLI11::CLI11)
facerig_test(recon_cli_test SOURCES recon_cli_test.cc
  DEPS facerig_recon_app facerig_recon_testing facerig_hw_sim_render LABEL unit TIMEOUT 900 COST 115)
if(TARGET recon_cli_test)
  target_compile_definitions(recon_cli_test PRIVATE FACERIG_RECON_BIN="$<TARGET_FILE:recon>")
  add_dependencies(recon_cli_test recon)  # the test runs the binary
  set_tests_properties(recon_cli_test PROPERTIES FIXTURES_REQUIRED landmark_model)
endif()
