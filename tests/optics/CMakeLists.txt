scancell_add_test(NAME optics_tests
  SOURCES camera_model_test.cc stripe_extractor_test.cc
  LIBS scancell::optics opencv_core opencv_calib3d)
