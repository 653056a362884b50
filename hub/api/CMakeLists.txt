livemap_library(NAME livemap_hub_api
  SOURCES api.cpp
  PUBLIC_DEPS livemap_hub_http livemap_hub_ingest livemap_hub_live livemap_hub_store nlohmann_json::nlohmann_json)
