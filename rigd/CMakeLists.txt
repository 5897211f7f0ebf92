# rigd, bottom-up: config -> camera/usb/trigger/feedback (hardware behind interfaces) -> store -> download ->
# capture -> control -> daemon; rigctl is the operators' console.
add_subdirectory(config)
add_subdirectory(camera)
add_subdirectory(usb)
add_subdirectory(trigger)
add_subdirectory(feedback)
add_subdirectory(store)
add_subdirectory(download)
add_subdirectory(capture)
add_subdirectory(control)
add_subdirectory(daemon)
add_subdirectory(rigctl)
