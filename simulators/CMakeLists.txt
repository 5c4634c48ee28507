# simulators/: the simulated cell (issue 5) — world clock, robot, axes, renderer and the device servers.
scancell_add_library(NAME simulators INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES world_clock.cc motion_profile.cc irb4400_kinematics.cc simulated_robot.cc
          abb_link_protocol.cc abb_link_server.cc
          simulated_axis.cc modbus_axis_server.cc
          scene_shapes.cc stripe_renderer.cc scene_config.cc world.cc
  DEPENDS geometry optics
  LIBS Eigen3::Eigen scancell_asio nlohmann_json::nlohmann_json PkgConfig::MODBUS)
