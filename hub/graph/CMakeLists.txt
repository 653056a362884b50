find_package(EXPAT REQUIRED)    # libexpat1-dev, for libosmium's XML reader
find_package(BZip2 REQUIRED)    # libbz2-dev
find_library(GEOGRAPHICLIB_LIBRARY NAMES Geographic GeographicLib REQUIRED)   # libgeographiclib-dev
livemap_library(NAME livemap_hub_graph
  SOURCES road_graph.cpp osm_loader.cpp
  PUBLIC_DEPS livemap_core
  PRIVATE_DEPS ${GEOGRAPHICLIB_LIBRARY} nlohmann_json::nlohmann_json fmt::fmt EXPAT::EXPAT BZip2::BZip2 ZLIB::ZLIB Threads::Threads)
