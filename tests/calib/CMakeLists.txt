scancell_add_test(NAME calib_tests
  SOURCES plane_fit_test.cc
  LIBS scancell::calib)
