livemap_library(NAME livemap_hub_fusion
  SOURCES fusion.cpp
  PUBLIC_DEPS livemap_core livemap_records Eigen3::Eigen
  PRIVATE_DEPS livemap_tracking livemap_geometry)
