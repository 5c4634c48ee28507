scancell_add_test(NAME optics_tests
  SOURCES camera_model_test.cc stripe_extractor_test.cc hole_grid_detector_test.cc
  LIBS scancell::optics opencv_core opencv_calib3d)
