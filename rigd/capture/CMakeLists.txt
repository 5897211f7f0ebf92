facerig_library(facerig_rigd_capture
  SOURCES hardware.cc capture_controller.cc lag_tracker.cc
  DEPS facerig_rigd_download facerig_rigd_usb facerig_rigd_trigger facerig_rigd_feedback facerig_rigd_camera facerig_session
       facerig_rigd_config facerig_rigd_backend)
facerig_test(lag_tracker_test SOURCES lag_tracker_test.cc DEPS facerig_rigd_capture)
