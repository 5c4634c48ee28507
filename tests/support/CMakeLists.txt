# Helpers shared by the tests: temporary directories, child processes, a line-based TCP client.
add_library(scancell_test_support STATIC temp_directory.cc child_process.cc line_client.cc)
target_include_directories(scancell_test_support PUBLIC "${PROJECT_SOURCE_DIR}/tests")
target_link_libraries(scancell_test_support PUBLIC nlohmann_json::nlohmann_json)
scancell_set_warnings(scancell_test_support)
