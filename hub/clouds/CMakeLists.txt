livemap_library(NAME livemap_hub_clouds
  SOURCES cloud_field.cpp cloud_service.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records livemap_geometry livemap_hub_store Eigen3::Eigen
  PRIVATE_DEPS fmt::fmt nlohmann_json::nlohmann_json)
