# src/optics: camera models, laser plane, triangulation, stripe extraction, target detection (DESIGN.md
# §2.1–2.2). Public headers are Eigen-only; OpenCV stays inside the .cc files.
scancell_add_library(NAME optics
  SOURCES camera_model.cc opencv_camera_model.cc dlt_camera_model.cc laser_plane.cc reference_scanner.cc
  DEPENDS geometry
  LIBS Eigen3::Eigen)
