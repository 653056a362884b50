find_package(GDAL REQUIRED)   # libgdal-dev

livemap_library(NAME livemap_geometry
  SOURCES camera.cpp dsm.cpp raycast.cpp lut.cpp object_geometry.cpp
  PUBLIC_DEPS livemap_core livemap_config Eigen3::Eigen
  PRIVATE_DEPS GDAL::GDAL fmt::fmt Threads::Threads)
