facerig_library(facerig_rigd_rigctl
  SOURCES console.cc
  DEPS facerig_rigd_control)
add_executable(rigctl rigctl_main.cc)
target_link_libraries(rigctl PRIVATE facerig_rigd_rigctl CLI11::CLI11)
install(TARGETS rigctl RUNTIME DESTINATION bin)
