# The bilinear model: Tucker (HOSVD on the identity mode) of the subjects' rigs, incremental updates,
# versioned model files and their SQLite registry; fitting it to a TU mesh.
facerig_library(facerig_recon_bilinear
  SOURCES bilinear_model.cc colour_model.cc model_store.cc bilinear_fit.cc representation.cc
  DEPS facerig_recon_rig facerig_recon_register facerig_fs facerig_db facerig_image facerig_opencv facerig_base Eigen3::Eigen)
facerig_test(bilinear_test SOURCES bilinear_test.cc DEPS facerig_recon_bilinear LABEL unit TIMEOUT 300)
facerig_benchmark(bilinear_bench SOURCES bilinear_bench.cc DEPS facerig_recon_bilinear facerig_recon_testing)
if(TARGET bilinear_bench)
  target_compile_definitions(bilinear_bench PRIVATE FACERIG_BINARY_DIR="${CMAKE_BINARY_DIR}")
endif()
