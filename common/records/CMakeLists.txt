livemap_library(NAME livemap_records
  SOURCES records.cpp
  PUBLIC_DEPS livemap_core)
