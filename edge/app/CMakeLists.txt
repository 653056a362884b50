livemap_library(NAME livemap_edge_app
  SOURCES edge_runner.cpp georeferencing.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records livemap_edge_capture livemap_edge_outbox livemap_geometry
  PRIVATE_DEPS fmt::fmt)

livemap_executable(NAME livemap-edge
  SOURCES main.cpp
  DEPS livemap_edge_app livemap_dds livemap_cli)
