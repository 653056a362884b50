cmake_minimum_required(VERSION 3.25)
project(livemap VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "City street cameras as a live, anonymous map")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 11)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

option(LIVEMAP_WERROR "Treat warnings as errors" ON)
option(LIVEMAP_ASAN "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(LIVEMAP_TSAN "Build with ThreadSanitizer" OFF)
option(LIVEMAP_BUILD_TESTS "Build the tests and benchmarks" ON)
if(LIVEMAP_ASAN AND LIVEMAP_TSAN)
  message(FATAL_ERROR "LIVEMAP_ASAN and LIVEMAP_TSAN cannot be combined")
endif()

include(common/cmake/LivemapTargets.cmake)
include(common/cmake/LivemapDependencies.cmake)

add_subdirectory(common)
add_subdirectory(edge)
add_subdirectory(hub)
include(common/cmake/LivemapPackaging.cmake)

if(LIVEMAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
