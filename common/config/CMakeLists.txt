facerig_library(facerig_config
  SOURCES config_reader.cc line_index.cc
  DEPS facerig_base facerig_fs nlohmann_json::nlohmann_json)
facerig_test(config_test SOURCES config_reader_test.cc DEPS facerig_config)
