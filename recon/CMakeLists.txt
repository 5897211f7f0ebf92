add_subdirectory(geom)
add_subdirectory(mesh)
add_subdirectory(scan)
add_subdirectory(template)
