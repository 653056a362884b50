livemap_library(NAME livemap_config
  SOURCES schema.cpp schemas.cpp
  PUBLIC_DEPS livemap_core ${LIVEMAP_YAML_TARGET}
  PRIVATE_DEPS fmt::fmt)
