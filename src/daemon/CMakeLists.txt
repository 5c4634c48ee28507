scancell_add_library(NAME daemon
  SOURCES daemon_config.cc
  DEPENDS base
  LIBS nlohmann_json::nlohmann_json)

scancell_add_executable(NAME scancelld LAYER daemon
  SOURCES scancelld_main.cc hardware_drivers.cc web_console.cc
  DEPENDS daemon api web jobs store drivers abb modbus aravis simulators
  LIBS spdlog::spdlog PkgConfig::SYSTEMD scancell_asio CLI11::CLI11)

# The browser console's files: installed with the daemon (src/web/CMakeLists.txt), or the source tree's.
target_compile_definitions(scancelld PRIVATE
  SCANCELL_CONSOLE_INSTALL_DIR="${CMAKE_INSTALL_FULL_DATADIR}/scancell/console"
  SCANCELL_CONSOLE_SOURCE_DIR="${PROJECT_SOURCE_DIR}/src/web/console")

install(TARGETS scancelld RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
