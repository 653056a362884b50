find_library(GEOGRAPHICLIB_LIBRARY NAMES Geographic GeographicLib REQUIRED)   # libgeographiclib-dev
livemap_library(NAME livemap_hub_graph
  SOURCES road_graph.cpp
  PUBLIC_DEPS livemap_core
  PRIVATE_DEPS ${GEOGRAPHICLIB_LIBRARY} nlohmann_json::nlohmann_json fmt::fmt)
