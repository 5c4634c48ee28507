# src/calib: fits (plane, circle, sphere), scanner, TCP and turntable calibration (DESIGN.md §2, §3).
scancell_add_library(NAME calib
  SOURCES plane_fit.cc
  DEPENDS geometry optics
  LIBS Eigen3::Eigen Ceres::ceres)
