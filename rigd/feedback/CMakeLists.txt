facerig_library(facerig_rigd_feedback
  SOURCES feedback.cc
  DEPS facerig_rig facerig_hw_sim_rig PkgConfig::GPIOD Threads::Threads)
