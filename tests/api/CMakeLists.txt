scancell_add_test(NAME api_tests
  SOURCES json_rpc_test.cc json_rpc_server_test.cc cell_methods_test.cc
  LIBS scancell::api scancell_test_support scancell_asio ZLIB::ZLIB)
