scancell_add_test(NAME simulators_tests
  SOURCES irb4400_kinematics_test.cc simulated_robot_test.cc motion_profile_test.cc world_clock_test.cc
          abb_link_server_test.cc abb_link_test_client.cc
          simulated_axis_test.cc modbus_axis_server_test.cc
          stripe_renderer_test.cc world_test.cc testing_scene.cc
  LIBS scancell::simulators PkgConfig::MODBUS scancell_test_support)
