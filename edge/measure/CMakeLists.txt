livemap_library(NAME livemap_edge_measure
  SOURCES segment_meter.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records livemap_geometry livemap_edge_tracking Eigen3::Eigen)
