find_package(GDAL REQUIRED)   # libgdal-dev
livemap_library(NAME livemap_hub_scene
  SOURCES scene.cpp streets.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_geometry Eigen3::Eigen nlohmann_json::nlohmann_json
  PRIVATE_DEPS GDAL::GDAL fmt::fmt opencv_core opencv_imgproc opencv_ximgproc opencv_imgcodecs)
