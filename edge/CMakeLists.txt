add_subdirectory(capture)
add_subdirectory(outbox)
add_subdirectory(calib)
add_subdirectory(app)
