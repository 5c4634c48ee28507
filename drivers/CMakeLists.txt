# drivers/: the device interfaces (camera, robot, axis, device errors), the driver registry chosen by config,
# the clock mapper and the settings reader: a library of its own, below the hardware drivers, so jobs and the
# simulators depend on the interfaces. The hardware drivers are one library per folder below it: abb/
# (scanlink client and its one codec; rapid/ holds the controller side), modbus/ (axes over a register bus)
# and aravis/ (GigE Vision camera). Each talks through a transport interface (socket or in-memory).
scancell_add_library(NAME drivers
  INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES device_error.cc camera.cc camera_frame_path.cc robot.cc driver_registry.cc clock_mapper.cc
  DEPENDS base geometry
  LIBS nlohmann_json::nlohmann_json Threads::Threads)

add_subdirectory(abb)
add_subdirectory(modbus)
add_subdirectory(aravis)
