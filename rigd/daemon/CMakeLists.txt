facerig_library(facerig_rigd_daemon
  SOURCES daemon.cc
  DEPS facerig_rigd_capture facerig_rigd_control)
add_executable(rigd rigd_main.cc)
target_link_libraries(rigd PRIVATE facerig_rigd_daemon CLI11::CLI11)
install(TARGETS rigd RUNTIME DESTINATION bin)
