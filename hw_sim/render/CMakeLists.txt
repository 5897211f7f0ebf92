facerig_library(facerig_hw_sim_render
  SOURCES rig_layout.cc renderer.cc scene.cc target.cc board.cc render_source.cc render_cli.cc
  DEPS facerig_camera facerig_hw_sim_face facerig_hw_sim_rig facerig_image facerig_jpeg facerig_rig)


add_executable(hwsim-render render_main.cc)
target_link_libraries(hwsim-render PRIVATE facerig_hw_sim_render CLI11::CLI11)
facerig_test(render_test SOURCES render_test.cc DEPS facerig_hw_sim_render LABEL unit TIMEOUT 600)
facerig_benchmark(render_bench SOURCES render_bench.cc DEPS facerig_hw_sim_render)
if(TARGET render_bench)
  target_compile_definitions(render_bench PRIVATE FACERIG_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
