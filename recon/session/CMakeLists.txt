facerig_library(facerig_recon_session
  SOURCES capture_stages.cc stage_ledger.cc pipeline.cc
  DEPS facerig_recon_register facerig_recon_dpmap facerig_recon_texture facerig_recon_report facerig_recon_landmarks
       facerig_recon_detect facerig_recon_triangulate facerig_recon_scan facerig_recon_mvs facerig_camera
       facerig_protocol facerig_session facerig_fs)
target_compile_definitions(facerig_recon_session PRIVATE FACERIG_VERSION="${PROJECT_VERSION}")
facerig_test(stage_ledger_test SOURCES stage_ledger_test.cc DEPS facerig_recon_session LABEL unit)
facerig_benchmark(capture_accuracy_bench SOURCES capture_accuracy_bench.cc
  DEPS facerig_recon_session facerig_recon_eval facerig_recon_testing_rig)
if(TARGET capture_accuracy_bench)
  target_compile_definitions(capture_accuracy_bench PRIVATE FACERIG_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                                            FACERIG_BINARY_DIR="${CMAKE_BINARY_DIR}")
endif()
