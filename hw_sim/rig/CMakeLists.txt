facerig_library(facerig_hw_sim_rig
  SOURCES photometry.cc shutter_timing.cc sim_options.cc pattern_source.cc sim_world.cc
  DEPS facerig_rig facerig_fs facerig_jpeg PkgConfig::TURBOJPEG Threads::Threads)
facerig_test(sim_world_test SOURCES sim_world_test.cc DEPS facerig_hw_sim_rig)
