livemap_library(NAME livemap_edge_capture
  SOURCES video_file_source.cpp
  PUBLIC_DEPS livemap_core livemap_config opencv_core opencv_videoio
  PRIVATE_DEPS fmt::fmt)
