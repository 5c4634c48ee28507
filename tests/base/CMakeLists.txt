scancell_add_test(NAME base_tests
  SOURCES bounded_json_test.cc crc32_test.cc ply_file_test.cc settings_reader_test.cc
  LIBS scancell::base scancell_test_support)
