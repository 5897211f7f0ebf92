facerig_library(facerig_rigd_config
  SOURCES daemon_config.cc
  DEPS facerig_rig)
facerig_test(daemon_config_test SOURCES daemon_config_test.cc DEPS facerig_rigd_config)
