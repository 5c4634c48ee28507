scancell_add_test(NAME simulators_tests
  SOURCES simulated_robot_test.cc motion_profile_test.cc world_clock_test.cc
          abb_link_server_test.cc abb_link_test_client.cc
          simulated_axis_test.cc modbus_axis_server_test.cc
          stripe_renderer_test.cc world_test.cc testing_scene.cc gige_camera_test.cc scancell_sim_test.cc triangle_mesh_test.cc
          in_process_devices_test.cc
  LIBS scancell::simulators PkgConfig::MODBUS PkgConfig::ARAVIS scancell_test_support)
# The process tests start the simulator binary.
add_dependencies(simulators_tests scancell-sim)
