livemap_library(NAME livemap_config
  SOURCES schema.cpp schemas.cpp
  PUBLIC_DEPS livemap_core ${LIVEMAP_YAML_TARGET}
  PRIVATE_DEPS fmt::fmt)

livemap_executable(NAME livemap-config
  SOURCES tool/main.cpp
  DEPS livemap_config CLI11::CLI11)
