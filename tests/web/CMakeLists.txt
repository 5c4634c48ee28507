scancell_add_test(NAME web_tests
  SOURCES http_rules_test.cc web_server_test.cc
  LIBS scancell::web scancell_asio)

# The console in headless Chromium against the in-process simulated cell (skipped, exit 77, with the
# reason when Chromium cannot start). Screenshots go to the build tree (docs/images/ has the committed ones).
add_test(NAME web.console_in_browser
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/test_console_browser.py ${PROJECT_BINARY_DIR}
                 ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/screenshots)
set_tests_properties(web.console_in_browser PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77
                     RESOURCE_LOCK simulated_cell_cpu)
