execute_process(COMMAND git rev-parse --short=12 HEAD
                WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                OUTPUT_VARIABLE LIVEMAP_GIT_REVISION OUTPUT_STRIP_TRAILING_WHITESPACE
                ERROR_QUIET)
if(NOT LIVEMAP_GIT_REVISION)
  set(LIVEMAP_GIT_REVISION "unknown")
endif()
set(LIVEMAP_GENERATED_DIR ${PROJECT_BINARY_DIR}/generated)
configure_file(version.hpp.in ${LIVEMAP_GENERATED_DIR}/common/core/version.hpp @ONLY)
configure_file(features.hpp.in ${LIVEMAP_GENERATED_DIR}/common/core/features.hpp @ONLY)

livemap_library(NAME livemap_core
  SOURCES result.cpp time.cpp log.cpp signals.cpp service_notifier.cpp paths.cpp
  PUBLIC_DEPS spdlog::spdlog Threads::Threads)
if(LIVEMAP_HAVE_LIBSYSTEMD)
  target_link_libraries(livemap_core PRIVATE PkgConfig::LIBSYSTEMD)
endif()
target_include_directories(livemap_core PUBLIC $<BUILD_INTERFACE:${LIVEMAP_GENERATED_DIR}>)
