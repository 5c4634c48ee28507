scancell_add_test(NAME web_tests
  SOURCES http_rules_test.cc web_server_test.cc
  LIBS scancell::web scancell_asio)
