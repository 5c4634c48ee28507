scancell_add_test(NAME scan_tests
  SOURCES cell_chain_test.cc point_cloud_io_test.cc scan_recording_test.cc scan_planner_test.cc streaming_ply_writer_test.cc profile_pipeline_test.cc
  LIBS scancell::scan scancell_test_support)
