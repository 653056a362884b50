livemap_library(NAME livemap_hub_federation
  SOURCES shares.cpp district_exchange.cpp city_traffic.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_dds livemap_hub_graph livemap_hub_infer livemap_hub_store livemap_hub_traffic
  PRIVATE_DEPS fmt::fmt)
