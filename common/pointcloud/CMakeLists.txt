find_package(GDAL REQUIRED)   # libgdal-dev

livemap_library(NAME livemap_pointcloud
  SOURCES las.cpp surface.cpp
  PUBLIC_DEPS livemap_core Eigen3::Eigen
  PRIVATE_DEPS GDAL::GDAL fmt::fmt)
