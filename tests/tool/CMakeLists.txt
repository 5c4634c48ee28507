scancell_add_test(NAME tool_tests
  SOURCES tool_calibration_commands_test.cc scanner_tool_commands_test.cc preview_command_test.cc
  LIBS scancell::calib scancell::scan scancell_test_support nlohmann_json::nlohmann_json opencv_core
       opencv_imgcodecs)
add_dependencies(tool_tests scancell-tool)

# The three programs' command lines: --help, value checks, unknown options (tests/tool/test_command_lines.py).
add_test(NAME tool.command_lines COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_command_lines.py ${PROJECT_BINARY_DIR})
set_tests_properties(tool.command_lines PROPERTIES TIMEOUT 120)
