livemap_library(NAME livemap_edge_perception
  SOURCES background_model.cpp detectors.cpp size_prior.cpp appearance.cpp
  PUBLIC_DEPS livemap_core livemap_config livemap_records livemap_geometry opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_imgcodecs opencv_dnn opencv_objdetect fmt::fmt)
