# src/calib: fits, TCP and turntable calibration, pose planning, Ceres cost functions (DESIGN.md §2.3–2.4).
scancell_add_library(NAME calib
  SOURCES
    sphere_fit.cc
    circle_fit.cc
    tcp_calibration.cc
    synthetic_sphere_scan.cc
    sphere_pose_planner.cc
  DEPENDS geometry
  LIBS Ceres::ceres Eigen3::Eigen)
