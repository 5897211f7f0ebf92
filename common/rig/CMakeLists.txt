facerig_library(facerig_rig
  SOURCES rig_spec.cc line_plan.cc
  DEPS facerig_config)
facerig_test(rig_spec_test SOURCES rig_spec_test.cc line_plan_test.cc DEPS facerig_rig)
