scancell_add_test(NAME tool_tests
  SOURCES tool_calibration_commands_test.cc scanner_tool_commands_test.cc preview_command_test.cc
  LIBS scancell::calib scancell::scan scancell_test_support nlohmann_json::nlohmann_json opencv_core
       opencv_imgcodecs)
add_dependencies(tool_tests scancell-tool)
