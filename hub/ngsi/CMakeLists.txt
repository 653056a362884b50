livemap_library(NAME livemap_hub_ngsi
  SOURCES ngsi_push.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_hub_api nlohmann_json::nlohmann_json
  PRIVATE_DEPS Boost::boost OpenSSL::SSL OpenSSL::Crypto fmt::fmt)
