facerig_library(facerig_jpeg
  SOURCES jpeg_file.cc
  DEPS facerig_base fmt::fmt)
facerig_test(jpeg_file_test SOURCES jpeg_file_test.cc DEPS facerig_jpeg PkgConfig::TURBOJPEG)
