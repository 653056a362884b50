find_package(GDAL REQUIRED)   # libgdal-dev
find_package(TIFF REQUIRED)   # libtiff-dev: GeoTIFF keys of a LAS handed to GDAL

livemap_library(NAME livemap_pointcloud
  SOURCES las.cpp surface.cpp
  PUBLIC_DEPS livemap_core Eigen3::Eigen
  PRIVATE_DEPS GDAL::GDAL TIFF::TIFF fmt::fmt)
