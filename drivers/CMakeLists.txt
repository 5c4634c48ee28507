# drivers/: the device interfaces (camera, robot, axis), the driver registry chosen by config, the clock
# mapper, and the real implementations: abb/ (scanlink client; rapid/ holds the controller side),
# modbus/ (libmodbus axes) and aravis/ (GigE Vision camera).
scancell_add_library(NAME drivers
  INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES device_error.cc camera.cc robot.cc driver_registry.cc hardware_drivers.cc clock_mapper.cc
          settings_reader.cc
          abb/scanlink_protocol.cc abb/scanlink_transport.cc abb/scanlink_connection.cc abb/abb_robot.cc
          modbus/axis_profile.cc modbus/libmodbus_bus.cc modbus/modbus_axis.cc
          aravis/aravis_camera.cc
  DEPENDS geometry
  LIBS nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_LIBS PkgConfig::MODBUS PkgConfig::ARAVIS)
