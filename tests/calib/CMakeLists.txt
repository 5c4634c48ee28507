scancell_add_test(NAME calib_tests
  SOURCES tcp_calibration_test.cc
  LIBS scancell::calib)
