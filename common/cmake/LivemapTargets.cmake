# Helpers that give every livemap target the same warnings, sanitizers and layout.
#
#   livemap_library(NAME <target> SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
#       One library per source folder. Its public include root is the project root, so
#       headers are included by their path: #include "common/core/result.hpp".
#   livemap_executable(NAME <binary> SOURCES ... [DEPS ...])
#       A thin main over libraries; lands in build/bin/.

set(LIVEMAP_WARNINGS -Wall -Wextra -Wshadow -Wnon-virtual-dtor -Wold-style-cast
    -Wcast-align -Woverloaded-virtual -Wpedantic -Wimplicit-fallthrough
    -Wno-missing-field-initializers)  # designated initializers omit defaults on purpose
set(LIVEMAP_C_WARNINGS -Wall -Wextra)

add_library(livemap_build_flags INTERFACE)
target_compile_options(livemap_build_flags INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:${LIVEMAP_WARNINGS}>
  $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<BOOL:${LIVEMAP_WERROR}>>:-Werror>)
if(LIVEMAP_ASAN)
  target_compile_options(livemap_build_flags INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(livemap_build_flags INTERFACE -fsanitize=address,undefined)
endif()
if(LIVEMAP_FUZZ)
  target_compile_options(livemap_build_flags INTERFACE -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                         -fno-sanitize-recover=undefined)
  target_link_options(livemap_build_flags INTERFACE -fsanitize=address,undefined)
endif()
if(LIVEMAP_TSAN)
  # -Wno-tsan: GCC warns on atomic_thread_fence inside Asio, which TSan cannot model.
  target_compile_options(livemap_build_flags INTERFACE -fsanitize=thread -fno-omit-frame-pointer -Wno-tsan)
  target_link_options(livemap_build_flags INTERFACE -fsanitize=thread)
endif()

function(livemap_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SOURCES})
  target_include_directories(${ARG_NAME} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE livemap_build_flags ${ARG_PRIVATE_DEPS})
  set_target_properties(${ARG_NAME} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()

function(livemap_executable)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS" ${ARGN})
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE livemap_build_flags ${ARG_DEPS})
endfunction()

# Where the idlc-generated wire header is exposed as common/dds/livemap_records.h.
set(LIVEMAP_WIRE_INCLUDE ${PROJECT_BINARY_DIR}/generated-wire)
