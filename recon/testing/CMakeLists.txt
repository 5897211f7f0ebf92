# Synthetic scans with ground truth, for recon's tests and benchmarks only.
facerig_library(facerig_recon_testing
  SOURCES sim_scan.cc
  DEPS facerig_hw_sim_face facerig_recon_mesh facerig_recon_template)
target_compile_definitions(facerig_recon_testing PRIVATE FACERIG_SOURCE_DIR_RECON="${CMAKE_SOURCE_DIR}"
                                                        FACERIG_BINARY_DIR_RECON="${CMAKE_BINARY_DIR}")
# The template without blendshapes, loaded once (tests that need only its topology and landmarks).
facerig_library(facerig_recon_testing_skin SOURCES skin_template.cc DEPS facerig_recon_template)
# Rendered captures of the simulated rig (photos with their true cameras, and the scene's truth).
facerig_library(facerig_recon_testing_rig
  SOURCES rig_capture.cc
  DEPS facerig_recon_testing facerig_hw_sim_render facerig_config facerig_rig)
target_compile_definitions(facerig_recon_testing_rig PRIVATE FACERIG_SOURCE_DIR_RECON="${CMAKE_SOURCE_DIR}")
