livemap_library(NAME livemap_hub_http
  SOURCES http.cpp access.cpp
  PUBLIC_DEPS livemap_core
  PRIVATE_DEPS Boost::boost nlohmann_json::nlohmann_json fmt::fmt OpenSSL::SSL OpenSSL::Crypto ${LIVEMAP_YAML_TARGET})
