livemap_library(NAME livemap_edge_tracking
  SOURCES tracker.cpp mot_metrics.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records livemap_geometry livemap_tracking livemap_edge_perception Eigen3::Eigen)
