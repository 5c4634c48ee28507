# The HTTP server (issue 18): the browser console, clouds and pictures over HTTP, JSON-RPC over WebSocket.
# Beast is used in web_server.cc only (its headers are heavy); web_server.h names none of it.
scancell_add_library(NAME web
  SOURCES http_rules.cc web_server.cc
  DEPENDS base api
  LIBS nlohmann_json::nlohmann_json scancell_asio spdlog::spdlog)

# The console's files, served from here when installed (web.console_directory's default).
install(DIRECTORY console/ DESTINATION ${CMAKE_INSTALL_DATADIR}/scancell/console)
