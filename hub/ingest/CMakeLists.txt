livemap_library(NAME livemap_hub_ingest
  SOURCES ingest.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records livemap_geometry livemap_hub_graph livemap_hub_live livemap_hub_store
  PRIVATE_DEPS fmt::fmt)
