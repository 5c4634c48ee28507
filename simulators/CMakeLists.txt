# simulators/: the simulated cell (issue 5) — world clock, robot, axes, renderer, the device servers and the
# in-process devices (driver "simulated": the real robot and axis drivers over in-memory transports onto the
# world's devices, and the camera over the drivers' interface).
# The camera's GenICam description is compiled in (and written to a temporary file for Aravis at start).
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/scancell-sim-camera.xml" SCANCELL_CAMERA_XML)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS scancell-sim-camera.xml)
configure_file(camera_genicam_xml.cc.in "${CMAKE_CURRENT_BINARY_DIR}/camera_genicam_xml.cc" @ONLY)

scancell_add_library(NAME simulators INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES world_clock.cc motion_profile.cc simulated_robot.cc
          abb_link_server.cc in_process_scanlink_transport.cc
          simulated_axis.cc corrupt_reply.cc modbus_axis_server.cc
          scene_shapes.cc triangle_mesh.cc stripe_renderer.cc scene_config.cc world.cc
          gige_camera.cc "${CMAKE_CURRENT_BINARY_DIR}/camera_genicam_xml.cc" simulated_cell.cc
          in_process_devices.cc in_memory_register_bus.cc in_process_camera.cc
  DEPENDS base geometry optics drivers abb modbus
  LIBS Eigen3::Eigen scancell_asio nlohmann_json::nlohmann_json PkgConfig::MODBUS PkgConfig::ARAVIS)

# The simulator program. A plain add_executable: the layer table lists what a layer may use, not itself.
add_executable(scancell-sim scancell_sim_main.cc)
target_link_libraries(scancell-sim PRIVATE scancell::simulators CLI11::CLI11)
scancell_set_warnings(scancell-sim)
install(TARGETS scancell-sim RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
