# Integration tests against the simulated rig.
set(FACERIG_IT_DEPS facerig_rigd_capture facerig_jpeg)
facerig_test(capture_protocol_test SOURCES capture_protocol_test.cc DEPS ${FACERIG_IT_DEPS}
  LABEL integration TIMEOUT 600)
