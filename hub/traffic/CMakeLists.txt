livemap_library(NAME livemap_hub_traffic
  SOURCES traffic_service.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_hub_graph livemap_hub_infer livemap_hub_live livemap_hub_store
  PRIVATE_DEPS fmt::fmt)
