livemap_library(NAME livemap_records
  SOURCES records.cpp records_json.cpp
  PUBLIC_DEPS livemap_core nlohmann_json::nlohmann_json)
