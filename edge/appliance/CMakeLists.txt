livemap_library(NAME livemap_edge_appliance
  SOURCES appliance.cpp gpiod_gpio.cpp board.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records
  PRIVATE_DEPS fmt::fmt)
if(LIVEMAP_HAVE_LIBGPIOD)
  target_link_libraries(livemap_edge_appliance PRIVATE PkgConfig::LIBGPIOD)
endif()
# Where a camera's `board` is looked up: the installed profiles, then this source tree's.
target_compile_definitions(livemap_edge_appliance PRIVATE
  LIVEMAP_SOURCE_BOARDS_DIR="${PROJECT_SOURCE_DIR}/boards")
