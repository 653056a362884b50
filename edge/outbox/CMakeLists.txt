livemap_library(NAME livemap_edge_outbox
  SOURCES outbox.cpp sender.cpp
  PUBLIC_DEPS livemap_core livemap_records livemap_sqlite
  PRIVATE_DEPS fmt::fmt nlohmann_json::nlohmann_json)
