facerig_library(facerig_recon_session
  SOURCES capture_stages.cc stage_ledger.cc pipeline.cc
  DEPS facerig_recon_register facerig_recon_dpmap facerig_recon_texture facerig_recon_report facerig_recon_landmarks
       facerig_recon_detect facerig_recon_triangulate facerig_recon_scan facerig_recon_mvs facerig_camera
       facerig_protocol facerig_session facerig_fs)
target_compile_definitions(facerig_recon_session PRIVATE FACERIG_VERSION="${PROJECT_VERSION}")
facerig_test(stage_ledger_test SOURCES stage_ledger_test.cc DEPS facerig_recon_session LABEL unit)
