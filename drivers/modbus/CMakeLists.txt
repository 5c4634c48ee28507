# drivers/modbus: stepper axes behind Modbus drives (modbus-axis.md): register-map profiles, the register-bus
# transport (libmodbus here; the simulators add an in-memory bus) and the axis driver.
scancell_add_library(NAME modbus
  INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES axis_profile.cc libmodbus_bus.cc modbus_axis.cc
  DEPENDS base drivers geometry
  LIBS nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_LIBS PkgConfig::MODBUS)
