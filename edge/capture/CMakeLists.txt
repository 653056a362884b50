livemap_library(NAME livemap_edge_capture
  SOURCES video_file_source.cpp image_directory_source.cpp
  PUBLIC_DEPS livemap_core livemap_config opencv_core opencv_videoio opencv_imgcodecs
  PRIVATE_DEPS fmt::fmt)
