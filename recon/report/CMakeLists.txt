facerig_library(facerig_recon_report
  SOURCES quality_report.cc
  DEPS facerig_recon_register facerig_recon_uvmap facerig_image facerig_fs nlohmann_json::nlohmann_json)
