scancell_add_library(NAME daemon
  SOURCES daemon_config.cc
  DEPENDS base
  LIBS nlohmann_json::nlohmann_json)

scancell_add_executable(NAME scancelld LAYER daemon
  SOURCES scancelld_main.cc hardware_drivers.cc
  DEPENDS daemon api jobs store drivers abb modbus aravis simulators
  LIBS spdlog::spdlog PkgConfig::SYSTEMD scancell_asio CLI11::CLI11)

install(TARGETS scancelld RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
