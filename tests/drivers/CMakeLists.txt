scancell_add_test(NAME drivers_tests
  SOURCES clock_mapper_test.cc driver_registry_test.cc
  LIBS scancell::drivers)

scancell_add_test(NAME abb_robot_tests
  SOURCES abb_robot_test.cc scripted_abb_controller.cc
  LIBS scancell::drivers TIMEOUT 60)

scancell_add_test(NAME modbus_axis_tests
  SOURCES modbus_axis_test.cc
  LIBS scancell::drivers scancell_test_support PkgConfig::MODBUS TIMEOUT 60)
target_link_libraries(modbus_axis_tests PRIVATE util)  # openpty
