# Header-only: the start-up options shared by the binaries.
add_library(livemap_cli INTERFACE)
target_include_directories(livemap_cli INTERFACE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
target_link_libraries(livemap_cli INTERFACE livemap_core CLI11::CLI11)
