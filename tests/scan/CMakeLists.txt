scancell_add_test(NAME scan_tests SOURCES scan_planner_test.cc LIBS scancell::scan)
