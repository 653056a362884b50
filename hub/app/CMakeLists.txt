livemap_library(NAME livemap_hub_app
  SOURCES hub_runner.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_dds livemap_hub_http livemap_hub_ingest livemap_hub_live livemap_hub_store
  PRIVATE_DEPS livemap_hub_api)

livemap_executable(NAME livemap-hub
  SOURCES main.cpp
  DEPS livemap_hub_app livemap_cli)
