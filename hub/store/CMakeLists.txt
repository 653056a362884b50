livemap_library(NAME livemap_hub_store
  SOURCES migrations.cpp sqlite_store.cpp
  PUBLIC_DEPS livemap_core livemap_records livemap_sqlite
  PRIVATE_DEPS fmt::fmt nlohmann_json::nlohmann_json)
