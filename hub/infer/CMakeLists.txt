livemap_library(NAME livemap_hub_infer
  SOURCES gaussian.cpp graph_filter.cpp road_model.cpp backtest.cpp partition.cpp district.cpp
  PUBLIC_DEPS livemap_core livemap_hub_graph Eigen3::Eigen
  PRIVATE_DEPS fmt::fmt)
