facerig_library(facerig_recon_texture
  SOURCES texture.cc vertex_colour.cc
  DEPS facerig_recon_dpmap facerig_recon_uvmap facerig_camera facerig_image facerig_fs fmt::fmt)
facerig_test(texture_test SOURCES texture_test.cc
  DEPS facerig_recon_texture facerig_recon_template facerig_hw_sim_render facerig_recon_testing LABEL unit TIMEOUT 600)
facerig_benchmark(texture_bench SOURCES texture_bench.cc DEPS facerig_recon_texture facerig_recon_template facerig_hw_sim_render facerig_recon_testing)
if(TARGET texture_bench)
  target_compile_definitions(texture_bench PRIVATE FACERIG_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
facerig_test(vertex_colour_test SOURCES vertex_colour_test.cc DEPS facerig_recon_texture LABEL unit)
