add_subdirectory(capture)
add_subdirectory(calib)
add_subdirectory(app)
