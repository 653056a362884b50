add_subdirectory(core)
add_subdirectory(records)
add_subdirectory(config)
add_subdirectory(dds)
