find_package(prometheus-cpp CONFIG REQUIRED)   # prometheus-cpp-dev
find_package(ZLIB REQUIRED)
livemap_library(NAME livemap_hub_api
  SOURCES api.cpp metrics.cpp ngsi_ld.cpp scene_api.cpp
  PUBLIC_DEPS livemap_hub_http livemap_hub_ingest livemap_hub_live livemap_hub_store livemap_hub_graph livemap_hub_clouds livemap_hub_traffic livemap_hub_scene livemap_geometry
              nlohmann_json::nlohmann_json prometheus-cpp::core
  PRIVATE_DEPS ZLIB::ZLIB fmt::fmt opencv_core opencv_imgcodecs)
