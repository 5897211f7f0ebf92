facerig_library(facerig_image
  SOURCES image_io.cc
  DEPS facerig_base PNG::PNG PkgConfig::TURBOJPEG)
