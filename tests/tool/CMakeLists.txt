scancell_add_test(NAME tool_tests
  SOURCES tool_calibration_commands_test.cc
  LIBS scancell::calib scancell::scan scancell_test_support nlohmann_json::nlohmann_json)
add_dependencies(tool_tests scancell-tool)
