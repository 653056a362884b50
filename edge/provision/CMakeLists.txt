livemap_library(NAME livemap_edge_provision
  SOURCES provision.cpp site_ca.cpp
  PUBLIC_DEPS livemap_core livemap_config
  PRIVATE_DEPS livemap_dds livemap_edge_app livemap_edge_calib livemap_edge_outbox livemap_geometry ${LIVEMAP_YAML_TARGET}
               OpenSSL::Crypto fmt::fmt nlohmann_json::nlohmann_json)

livemap_executable(NAME livemap-provision
  SOURCES main.cpp
  DEPS livemap_edge_provision CLI11::CLI11 nlohmann_json::nlohmann_json)
