add_subdirectory(base)
add_subdirectory(fs)
add_subdirectory(config)
add_subdirectory(db)
