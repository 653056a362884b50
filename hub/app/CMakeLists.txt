livemap_library(NAME livemap_hub_app
  SOURCES hub_runner.cpp backtest_cli.cpp graph_cli.cpp backup_cli.cpp token_cli.cpp streets_cli.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_sqlite livemap_dds livemap_geometry livemap_hub_http livemap_hub_ingest livemap_hub_live
              livemap_hub_store livemap_hub_graph livemap_hub_api livemap_hub_mqtt livemap_hub_ngsi livemap_hub_infer livemap_hub_traffic livemap_hub_federation livemap_hub_scene CLI11::CLI11
  PRIVATE_DEPS fmt::fmt nlohmann_json::nlohmann_json opencv_core opencv_imgproc opencv_imgcodecs)
target_compile_definitions(livemap_hub_app PRIVATE
  LIVEMAP_BUILD_WEB_DIR="${CMAKE_BINARY_DIR}/web")

livemap_executable(NAME livemap-hub
  SOURCES main.cpp
  DEPS livemap_hub_app livemap_cli)
