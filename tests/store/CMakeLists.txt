scancell_add_test(NAME store_tests SOURCES cell_store_test.cc LIBS scancell::store scancell_test_support)
