facerig_library(facerig_rigd_backend
  SOURCES rig_backend.cc
  DEPS facerig_rigd_camera facerig_rigd_trigger facerig_rigd_feedback facerig_rigd_usb facerig_rigd_config
       facerig_rigd_control fmt::fmt)
