# drivers/: the device interfaces (camera, robot, axis), the driver registry chosen by config, the clock
# mapper, and the real implementations (aravis/, abb/, modbus/) as they land (issue 6).
scancell_add_library(NAME drivers
  INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES device_error.cc camera.cc robot.cc driver_registry.cc hardware_drivers.cc clock_mapper.cc
  DEPENDS geometry
  LIBS nlohmann_json::nlohmann_json)
