livemap_library(NAME livemap_hub_live
  SOURCES camera_registry.cpp live_map.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records livemap_hub_fusion)
