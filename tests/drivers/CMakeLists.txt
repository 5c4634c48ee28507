scancell_add_test(NAME drivers_tests
  SOURCES clock_mapper_test.cc driver_registry_test.cc
  LIBS scancell::drivers)
