facerig_library(facerig_rigd_daemon
  SOURCES daemon.cc
  DEPS facerig_rigd_capture facerig_rigd_control)
add_executable(rigd rigd_main.cc)
target_link_libraries(rigd PRIVATE facerig_rigd_daemon CLI11::CLI11)
if(FACERIG_SIM_BACKEND)
  target_link_libraries(rigd PRIVATE facerig_rigd_sim)
  target_compile_definitions(rigd PRIVATE FACERIG_SIM_BACKEND=1)
endif()
install(TARGETS rigd RUNTIME DESTINATION bin)
