scancell_add_test(NAME drivers_tests
  SOURCES clock_mapper_test.cc driver_registry_test.cc
  LIBS scancell::drivers)

scancell_add_test(NAME abb_robot_tests
  SOURCES abb_robot_test.cc scripted_abb_controller.cc
  LIBS scancell::drivers TIMEOUT 60)
