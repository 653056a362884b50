find_package(PkgConfig REQUIRED)
pkg_check_modules(MOSQUITTO REQUIRED IMPORTED_TARGET libmosquitto)   # libmosquitto-dev
livemap_library(NAME livemap_hub_mqtt
  SOURCES mqtt_publisher.cpp topics.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_hub_api
  PRIVATE_DEPS PkgConfig::MOSQUITTO fmt::fmt nlohmann_json::nlohmann_json)
