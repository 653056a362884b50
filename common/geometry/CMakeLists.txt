find_package(GDAL REQUIRED)   # libgdal-dev
find_package(PkgConfig REQUIRED)
pkg_check_modules(PROJ REQUIRED IMPORTED_TARGET proj)   # libproj-dev

livemap_library(NAME livemap_geometry
  SOURCES camera.cpp crs.cpp dsm.cpp raycast.cpp lut.cpp object_geometry.cpp polygon.cpp
  PUBLIC_DEPS livemap_core livemap_config Eigen3::Eigen
  PRIVATE_DEPS GDAL::GDAL PkgConfig::PROJ fmt::fmt Threads::Threads)
