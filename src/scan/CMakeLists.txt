scancell_add_library(NAME scan
  SOURCES scan_planner.cc
  DEPENDS geometry optics calib
  LIBS Eigen3::Eigen)
