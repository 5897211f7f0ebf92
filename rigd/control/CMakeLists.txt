facerig_library(facerig_rigd_control
  SOURCES protocol.cc control_server.cc control_client.cc
  DEPS facerig_base nlohmann_json::nlohmann_json Boost::system Threads::Threads fmt::fmt)
facerig_test(protocol_test SOURCES protocol_test.cc DEPS facerig_rigd_control)
if(FACERIG_FUZZ)
  # clang -fsanitize=fuzzer: build/rigd/control/protocol_fuzz fuzz_corpus/
  foreach(target protocol_fuzz control_server_fuzz)
    add_executable(${target} ${target}.cc)
    target_link_libraries(${target} PRIVATE facerig_rigd_control)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  endforeach()
endif()
