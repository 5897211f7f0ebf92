facerig_library(facerig_protocol
  SOURCES expression_protocol.cc
  DEPS facerig_config)
facerig_test(expression_protocol_test SOURCES expression_protocol_test.cc DEPS facerig_protocol)
