livemap_library(NAME livemap_sqlite
  SOURCES sqlite.cpp
  PUBLIC_DEPS livemap_core SQLite::SQLite3
  PRIVATE_DEPS fmt::fmt)
