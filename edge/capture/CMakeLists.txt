livemap_library(NAME livemap_edge_capture
  SOURCES video_file_source.cpp image_directory_source.cpp v4l2_source.cpp
  PUBLIC_DEPS livemap_core livemap_config opencv_core opencv_videoio opencv_imgcodecs
  PRIVATE_DEPS fmt::fmt opencv_imgproc)

# libcamera (Raspberry Pi CSI cameras): built when libcamera-dev is installed (found in
# common/cmake/LivemapDependencies.cmake).
if(LIBCAMERA_FOUND)
  target_sources(livemap_edge_capture PRIVATE libcamera_source.cpp)
  target_link_libraries(livemap_edge_capture PRIVATE PkgConfig::LIBCAMERA)
endif()
