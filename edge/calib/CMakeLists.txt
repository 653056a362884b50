find_package(PkgConfig REQUIRED)
pkg_check_modules(PROJ REQUIRED IMPORTED_TARGET proj)   # libproj-dev
find_package(GDAL REQUIRED)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs calib3d)
find_package(Open3D REQUIRED GLOBAL)   # libopen3d-dev: registration (FPFH, RANSAC, point-to-plane ICP)

livemap_library(NAME livemap_edge_calib
  SOURCES calib.cpp importers.cpp camera_yaml.cpp surfaces.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_geometry livemap_pointcloud ${LIVEMAP_YAML_TARGET}
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_imgcodecs opencv_calib3d PkgConfig::PROJ GDAL::GDAL nlohmann_json::nlohmann_json fmt::fmt Open3D::Open3D)

livemap_executable(NAME livemap-calib
  SOURCES main.cpp
  DEPS livemap_edge_calib CLI11::CLI11 nlohmann_json::nlohmann_json)
