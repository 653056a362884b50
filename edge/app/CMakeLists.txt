livemap_library(NAME livemap_edge_app
  SOURCES edge_runner.cpp georeferencing.cpp sky_stage.cpp sky_cli.cpp
  PUBLIC_DEPS CLI11::CLI11 livemap_core livemap_config livemap_records livemap_edge_capture livemap_edge_outbox livemap_geometry livemap_edge_sky
  PRIVATE_DEPS fmt::fmt opencv_imgcodecs nlohmann_json::nlohmann_json)

livemap_executable(NAME livemap-edge
  SOURCES main.cpp
  DEPS livemap_edge_app livemap_dds livemap_cli)
