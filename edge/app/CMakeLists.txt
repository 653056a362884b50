livemap_library(NAME livemap_edge_app
  SOURCES edge_runner.cpp coverage.cpp georeferencing.cpp sky_stage.cpp sky_cli.cpp street_pipeline.cpp replay.cpp segments_cli.cpp mot_writer.cpp track_id_rotation.cpp
  PUBLIC_DEPS CLI11::CLI11 livemap_core livemap_config livemap_records livemap_edge_capture livemap_edge_outbox livemap_geometry livemap_edge_sky livemap_edge_perception livemap_edge_tracking livemap_edge_measure livemap_edge_appliance livemap_hub_graph
  PRIVATE_DEPS fmt::fmt opencv_imgcodecs nlohmann_json::nlohmann_json)

livemap_executable(NAME livemap-edge
  SOURCES main.cpp
  DEPS livemap_edge_app livemap_edge_sim livemap_dds livemap_cli)

# The default cloud classifier: trained at build time on WSISEG's annotated all-sky images
# when ../shared/data is beside the source tree (the data are not copied into the
# repository). Without them the edge falls back to the fixed NBRR threshold.
set(LIVEMAP_SKY_DATA ${PROJECT_SOURCE_DIR}/../shared/data/sky/wsiseg)
set(LIVEMAP_SKY_MODEL ${CMAKE_BINARY_DIR}/share/sky/default-forest.yml)
target_compile_definitions(livemap_edge_app PRIVATE
  LIVEMAP_BUILD_SKY_MODEL="${LIVEMAP_SKY_MODEL}")
if(EXISTS ${LIVEMAP_SKY_DATA}/images AND EXISTS ${LIVEMAP_SKY_DATA}/annotation)
  file(GLOB LIVEMAP_SKY_TRAINING ${LIVEMAP_SKY_DATA}/images/*.png ${LIVEMAP_SKY_DATA}/annotation/*.png)
  add_custom_command(OUTPUT ${LIVEMAP_SKY_MODEL}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_BINARY_DIR}/share/sky
    COMMAND livemap-edge sky-train --images ${LIVEMAP_SKY_DATA}/images --annotations ${LIVEMAP_SKY_DATA}/annotation
            --valid-mask ${LIVEMAP_SKY_DATA}/mask_cam.png -o ${LIVEMAP_SKY_MODEL}
    DEPENDS livemap-edge ${LIVEMAP_SKY_TRAINING}
    COMMENT "Training the default cloud classifier on WSISEG (about 15 s)")
  add_custom_target(livemap_sky_model ALL DEPENDS ${LIVEMAP_SKY_MODEL})
  message(STATUS "livemap: default cloud classifier trained from ${LIVEMAP_SKY_DATA}")
else()
  message(STATUS "livemap: no ${LIVEMAP_SKY_DATA}: sky cameras without sky.model use the fixed threshold")
endif()
