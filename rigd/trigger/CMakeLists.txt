facerig_library(facerig_rigd_trigger
  SOURCES fire_scheduler.cc line_triggers.cc
  DEPS facerig_rigd_camera facerig_rig PkgConfig::GPIOD)
facerig_test(trigger_test SOURCES trigger_test.cc DEPS facerig_rigd_trigger)
facerig_benchmark(trigger_bench SOURCES trigger_bench.cc DEPS facerig_rigd_trigger)
