# src/report: pictures for the people who run the cell (issue 8): a calibration report, a scan preview and
# a camera frame with its detected stripe, as PNG. Pure functions of plain data; the headers are free of
# OpenCV (it stays inside the .cc files), so the jobs that call them compile fast.
scancell_add_library(NAME report
  SOURCES picture.cc drawing.cc calibration_report_picture.cc scan_preview_picture.cc stripe_overlay_picture.cc
  DEPENDS geometry optics
  LIBS Eigen3::Eigen
  PRIVATE_LIBS opencv_core opencv_imgproc opencv_imgcodecs)
