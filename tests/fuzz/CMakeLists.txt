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
# Calibration seeds: one file of each imported format, gathered at configure time.
set(calib_seeds ${CMAKE_BINARY_DIR}/fuzz-seeds/calib)
file(MAKE_DIRECTORY ${calib_seeds})
foreach(seed video/pets2009-s2l1/View_001.xml calib-opentraj/ETH-seq_eth/H.txt calib-seattle/points.json
             calib-opentraj/Wildtrack/calibrations/intrinsic_original/intr_CVLab1.xml
             calib-opentraj/Wildtrack/calibrations/extrinsic/extr_CVLab1.xml)
  if(EXISTS ${LIVEMAP_SHARED_DATA}/${seed})
    file(COPY ${LIVEMAP_SHARED_DATA}/${seed} DESTINATION ${calib_seeds})
  endif()
endforeach()
livemap_fuzzer(fuzz_calib SOURCES fuzz_calib.cpp DEPS livemap_edge_calib GDAL::GDAL
  SEEDS ${calib_seeds} ${CMAKE_CURRENT_SOURCE_DIR}/seeds/calib)

# Small GeoTIFF seeds for the DSM loader, cut from a city DSM at configure time in several
# layouts (strips, tiles, compression, sample types) so the fuzzer starts inside libtiff's
# and GDAL's real paths. Nothing of the data is kept in the tree.
set(dsm_seeds ${CMAKE_BINARY_DIR}/fuzz-seeds/dsm)
file(MAKE_DIRECTORY ${dsm_seeds})
find_program(LIVEMAP_GDAL_TRANSLATE gdal_translate)
set(dsm_source ${LIVEMAP_SHARED_DATA}/dsm/goteborg/DSM_KRbig.tif)
if(LIVEMAP_GDAL_TRANSLATE AND EXISTS ${dsm_source})
  foreach(variant "plain;-srcwin;0;0;8;8" "deflate;-srcwin;10;10;16;16;-co;COMPRESS=DEFLATE"
                  "tiled;-srcwin;20;20;32;32;-co;TILED=YES;-co;BLOCKXSIZE=16;-co;BLOCKYSIZE=16"
                  "int16;-srcwin;0;0;12;12;-ot;Int16;-a_nodata;-9999" "lzw;-srcwin;5;5;9;7;-co;COMPRESS=LZW;-co;PREDICTOR=2")
    list(POP_FRONT variant name)
    if(NOT EXISTS ${dsm_seeds}/${name}.tif)
      execute_process(COMMAND ${LIVEMAP_GDAL_TRANSLATE} -q ${variant} ${dsm_source} ${dsm_seeds}/${name}.tif
                      RESULT_VARIABLE rc OUTPUT_QUIET ERROR_QUIET)
      file(REMOVE ${dsm_seeds}/${name}.tif.aux.xml)
    endif()
  endforeach()
endif()
livemap_fuzzer(fuzz_dsm SOURCES fuzz_dsm.cpp DEPS livemap_geometry GDAL::GDAL SEEDS ${dsm_seeds})
