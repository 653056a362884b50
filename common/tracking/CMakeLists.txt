livemap_library(NAME livemap_tracking
  SOURCES assignment.cpp clear_mot.cpp
  PUBLIC_DEPS Eigen3::Eigen)
