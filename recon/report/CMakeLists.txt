facerig_library(facerig_recon_report
  SOURCES quality_report.cc overlay.cc
  DEPS facerig_recon_register facerig_recon_uvmap facerig_recon_geom facerig_image facerig_fs facerig_opencv
    nlohmann_json::nlohmann_json fmt::fmt)
facerig_test(overlay_test SOURCES overlay_test.cc DEPS facerig_recon_report facerig_recon_testing_skin LABEL unit)
facerig_test(quality_report_test SOURCES quality_report_test.cc DEPS facerig_recon_report facerig_recon_testing_skin LABEL unit)
