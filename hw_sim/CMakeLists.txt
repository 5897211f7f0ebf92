add_subdirectory(rig)
add_subdirectory(face)
add_subdirectory(render)
