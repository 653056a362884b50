livemap_library(NAME livemap_edge_sky
  SOURCES sky_geometry.cpp cloud_mask.cpp sky_analyzer.cpp
  PUBLIC_DEPS livemap_core livemap_records livemap_geometry opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_ml opencv_video fmt::fmt)
