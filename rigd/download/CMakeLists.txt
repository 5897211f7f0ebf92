facerig_library(facerig_rigd_download
  SOURCES downloader.cc
  DEPS facerig_rigd_camera facerig_rigd_store facerig_rigd_config facerig_fs facerig_jpeg nlohmann_json::nlohmann_json)
