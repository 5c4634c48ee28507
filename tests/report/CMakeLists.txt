scancell_add_test(NAME report_tests
  SOURCES calibration_report_picture_test.cc scan_preview_picture_test.cc stripe_overlay_picture_test.cc
  LIBS scancell::report scancell_test_support opencv_core opencv_imgcodecs)
