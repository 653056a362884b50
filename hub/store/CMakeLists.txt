livemap_library(NAME livemap_hub_store
  SOURCES sqlite.cpp migrations.cpp sqlite_store.cpp
  PUBLIC_DEPS livemap_core livemap_records SQLite::SQLite3
  PRIVATE_DEPS fmt::fmt)
