# drivers/abb: the ABB robot through scanlink (abb-link.md): the codec, the transports (TCP; the simulators
# add an in-process pipe) and the client.
scancell_add_library(NAME abb
  INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES scanlink_protocol.cc scanlink_transport.cc scanlink_connection.cc abb_robot.cc
  DEPENDS base drivers geometry
  LIBS nlohmann_json::nlohmann_json Threads::Threads)
