facerig_library(facerig_rigd_feedback
  SOURCES feedback.cc
  DEPS facerig_rig PkgConfig::GPIOD Threads::Threads)
