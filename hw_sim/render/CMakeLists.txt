facerig_library(facerig_hw_sim_render
  SOURCES camera_model.cc rig_io.cc renderer.cc scene.cc render_source.cc render_cli.cc
  DEPS facerig_hw_sim_face facerig_hw_sim_rig facerig_image facerig_jpeg facerig_rig)


add_executable(hwsim-render render_main.cc)
target_link_libraries(hwsim-render PRIVATE facerig_hw_sim_render CLI11::CLI11)
facerig_test(render_test SOURCES render_test.cc DEPS facerig_hw_sim_render LABEL unit TIMEOUT 600)
