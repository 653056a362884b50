# libFuzzer harnesses (issue: nothing lost...). Built only with -DLIVEMAP_FUZZ=ON and clang,
# which instruments the whole build (-fsanitize=fuzzer-no-link plus ASan/UBSan):
#   cmake -S . -B build-fuzz -G Ninja -DCMAKE_C_COMPILER=clang-16 -DCMAKE_CXX_COMPILER=clang++-16 \
#         -DLIVEMAP_FUZZ=ON -DLIVEMAP_WERROR=OFF
#   cmake --build build-fuzz --target livemap_fuzzers
#   ctest --test-dir build-fuzz -L fuzz              # 30 s each (LIVEMAP_FUZZ_SECONDS)
# Seeds come from the repository's own configs and graphs and from ../shared/data; inputs
# that once crashed a harness are kept in regressions/<harness>/ and run first.
set(LIVEMAP_FUZZ_SECONDS 30 CACHE STRING "libFuzzer -max_total_time for each harness under ctest -L fuzz")
set(LIVEMAP_SHARED_DATA ${PROJECT_SOURCE_DIR}/../shared/data)
add_custom_target(livemap_fuzzers)

function(livemap_fuzzer NAME)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;SEEDS" ${ARGN})
  add_executable(${NAME} ${ARG_SOURCES})
  target_link_libraries(${NAME} PRIVATE livemap_build_flags ${ARG_DEPS})
  target_link_options(${NAME} PRIVATE -fsanitize=fuzzer)
  add_dependencies(livemap_fuzzers ${NAME})
  set(corpus ${CMAKE_BINARY_DIR}/fuzz-corpus/${NAME})
  file(MAKE_DIRECTORY ${corpus})
  set(dirs ${corpus})
  set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${NAME})
  if(EXISTS ${regressions})
    list(APPEND dirs ${regressions})
  endif()
  foreach(seed IN LISTS ARG_SEEDS)
    if(EXISTS ${seed})
      list(APPEND dirs ${seed})
    endif()
  endforeach()
  add_test(NAME fuzz/${NAME}
           COMMAND $<TARGET_FILE:${NAME}> -max_total_time=${LIVEMAP_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=10
                   -print_final_stats=1 ${dirs})
  set_tests_properties(fuzz/${NAME} PROPERTIES LABELS "fuzz" TIMEOUT 7200)
endfunction()

livemap_fuzzer(fuzz_config SOURCES fuzz_config.cpp DEPS livemap_config
  SEEDS ${PROJECT_SOURCE_DIR}/config/cameras ${PROJECT_SOURCE_DIR}/boards/rpi5)
livemap_fuzzer(fuzz_http SOURCES fuzz_http.cpp DEPS livemap_hub_http nlohmann_json::nlohmann_json
  SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/seeds/http)
livemap_fuzzer(fuzz_road_graph SOURCES fuzz_road_graph.cpp DEPS livemap_hub_graph
  SEEDS ${PROJECT_SOURCE_DIR}/config/sites)
livemap_fuzzer(fuzz_wire SOURCES fuzz_wire.cpp DEPS livemap_dds livemap_wire livemap_hub_ingest)
target_include_directories(fuzz_wire PRIVATE ${LIVEMAP_WIRE_INCLUDE})
livemap_fuzzer(fuzz_mot SOURCES fuzz_mot.cpp DEPS livemap_edge_tracking
  SEEDS ${CMAKE_CURRENT_SOURCE_DIR}/seeds/mot)
