facerig_library(facerig_rigd_download
  SOURCES downloader.cc
  DEPS facerig_rigd_camera facerig_rigd_usb facerig_session facerig_rigd_config facerig_fs facerig_jpeg nlohmann_json::nlohmann_json)
if(FACERIG_SIM_BACKEND)
  facerig_benchmark(download_bench SOURCES download_bench.cc DEPS facerig_rigd_download facerig_rigd_sim)
endif()
if(TARGET download_bench)
  target_compile_definitions(download_bench PRIVATE FACERIG_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
endif()
