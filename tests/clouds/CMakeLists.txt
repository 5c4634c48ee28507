# Cloud files as users' tools read them (issue 8): binary PLY headers, and Open3D when it is installed.
scancell_add_test(NAME cloud_files_tests
  SOURCES cloud_files_test.cc
  LIBS scancell::scan scancell_test_support)
