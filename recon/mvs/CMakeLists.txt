facerig_library(facerig_recon_mvs
  SOURCES colmap_format.cc colmap_runner.cc ncc_kernel.cc patch_match.cc mvs.cc
  DEPS facerig_recon_mesh facerig_camera facerig_image facerig_fs facerig_base facerig_opencv
       nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt)
facerig_test(mvs_test SOURCES mvs_test.cc
  DEPS facerig_recon_mvs facerig_recon_geom LABEL unit TIMEOUT 600)
facerig_test(ncc_kernel_test SOURCES ncc_kernel_test.cc DEPS facerig_recon_mvs LABEL unit)
facerig_benchmark(mvs_bench SOURCES mvs_bench.cc DEPS facerig_recon_mvs facerig_recon_testing facerig_hw_sim_render)
if(TARGET mvs_bench)
  target_compile_definitions(mvs_bench PRIVATE FACERIG_SOURCE_DIR="${CMAKE_SOURCE_DIR}" FACERIG_BINARY_DIR="${CMAKE_BINARY_DIR}")
endif()
