# Every external dependency is found here, once. The Debian 12 package that provides each
# is listed in boards/common/debian-packages.txt.

find_package(Threads REQUIRED)
find_package(CycloneDDS 0.10 REQUIRED)             # cyclonedds-dev (C API + idlc)
find_package(SQLite3 REQUIRED)                     # libsqlite3-dev
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs videoio ml video objdetect dnn)  # libopencv-dev
find_package(Eigen3 3.4 REQUIRED NO_MODULE)        # libeigen3-dev
find_package(Boost 1.74 REQUIRED)                  # libboost-dev (Beast, Asio: header-only)
find_package(yaml-cpp REQUIRED)                    # libyaml-cpp-dev
find_package(nlohmann_json 3.11 REQUIRED)          # nlohmann-json3-dev
find_package(OpenSSL 3 REQUIRED)                    # libssl-dev: site CA, token hashes, HTTPS
find_package(CLI11 REQUIRED)                       # libcli11-dev
find_package(spdlog REQUIRED)                      # libspdlog-dev
find_package(prometheus-cpp REQUIRED)              # prometheus-cpp-dev
find_package(PkgConfig REQUIRED)

# Hardware and OS integration: optional. A missing library leaves its backend out cleanly and
# says so; code asks livemap/features.hpp (LIVEMAP_HAVE_*) rather than guessing.
pkg_check_modules(LIBGPIOD IMPORTED_TARGET libgpiod>=1.6)
pkg_check_modules(LIBCAMERA IMPORTED_TARGET libcamera)
pkg_check_modules(LIBSYSTEMD IMPORTED_TARGET libsystemd)
foreach(feature LIBGPIOD LIBCAMERA LIBSYSTEMD)
  if(${feature}_FOUND)
    message(STATUS "livemap: ${feature} ${${feature}_VERSION} found: backend enabled")
    set(LIVEMAP_HAVE_${feature} 1)
  else()
    message(STATUS "livemap: ${feature} not found: its backend is left out")
    set(LIVEMAP_HAVE_${feature} 0)
  endif()
endforeach()

# The yaml-cpp 0.7 package exports a plain 'yaml-cpp' target.
if(TARGET yaml-cpp::yaml-cpp)
  set(LIVEMAP_YAML_TARGET yaml-cpp::yaml-cpp)
else()
  set(LIVEMAP_YAML_TARGET yaml-cpp)
endif()
