scancell_add_test(NAME daemon_config_tests
  SOURCES daemon_config_test.cc
  LIBS scancell::daemon scancell_test_support)

scancell_add_test(NAME scancelld_integration_tests
  SOURCES scancelld_integration_test.cc
  LIBS scancell_test_support nlohmann_json::nlohmann_json)
add_dependencies(scancelld_integration_tests scancelld)
target_compile_definitions(scancelld_integration_tests PRIVATE SCANCELLD_PATH="$<TARGET_FILE:scancelld>")
