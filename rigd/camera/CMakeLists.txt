facerig_library(facerig_rigd_camera
  SOURCES camera_registry.cc camera_worker.cc gphoto2_camera.cc
  DEPS facerig_rig PkgConfig::GPHOTO2 Threads::Threads)
facerig_test(camera_test SOURCES gphoto2_camera_test.cc DEPS facerig_rigd_camera facerig_jpeg)
