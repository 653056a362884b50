# The wire types: idlc generates C (livemap_records.c/.h) into the build tree.
idlc_generate(TARGET livemap_wire FILES livemap_records.idl WARNINGS no-implicit-extensibility)
set_target_properties(livemap_wire PROPERTIES POSITION_INDEPENDENT_CODE ON)

# idlc writes the header flat into the binary dir; expose it as common/dds/livemap_records.h.
# LIVEMAP_WIRE_INCLUDE is set in common/cmake/LivemapTargets.cmake (tests need it too).
add_custom_command(
  OUTPUT ${LIVEMAP_WIRE_INCLUDE}/common/dds/livemap_records.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${LIVEMAP_WIRE_INCLUDE}/common/dds
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_BINARY_DIR}/livemap_records.h
          ${LIVEMAP_WIRE_INCLUDE}/common/dds/livemap_records.h
  DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/livemap_records.h)
add_custom_target(livemap_wire_header DEPENDS ${LIVEMAP_WIRE_INCLUDE}/common/dds/livemap_records.h)

# Between hubs (federation): livemap_federation.c/.h, exposed the same way.
idlc_generate(TARGET livemap_federation_wire FILES livemap_federation.idl WARNINGS no-implicit-extensibility)
set_target_properties(livemap_federation_wire PROPERTIES POSITION_INDEPENDENT_CODE ON)
add_custom_command(
  OUTPUT ${LIVEMAP_WIRE_INCLUDE}/common/dds/livemap_federation.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${LIVEMAP_WIRE_INCLUDE}/common/dds
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_BINARY_DIR}/livemap_federation.h
          ${LIVEMAP_WIRE_INCLUDE}/common/dds/livemap_federation.h
  DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/livemap_federation.h)
add_custom_target(livemap_federation_wire_header DEPENDS ${LIVEMAP_WIRE_INCLUDE}/common/dds/livemap_federation.h)

livemap_library(NAME livemap_dds
  SOURCES cyclone.cpp adapters.cpp link.cpp federation.cpp
  PUBLIC_DEPS livemap_core livemap_records
  PRIVATE_DEPS livemap_wire livemap_federation_wire CycloneDDS::ddsc fmt::fmt)
add_dependencies(livemap_dds livemap_wire_header livemap_federation_wire_header)
# Only common/dds and its tests see the wire header and Cyclone's.
target_include_directories(livemap_dds PRIVATE ${LIVEMAP_WIRE_INCLUDE})
