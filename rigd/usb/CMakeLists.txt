facerig_library(facerig_rigd_usb
  SOURCES port_control.cc recovery.cc
  DEPS facerig_rigd_camera facerig_rigd_config PkgConfig::LIBUSB Threads::Threads fmt::fmt)
