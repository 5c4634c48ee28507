# drivers/aravis: the GigE Vision camera through Aravis 0.8 (gige-camera.md).
scancell_add_library(NAME aravis
  INCLUDE_ROOT "${PROJECT_SOURCE_DIR}"
  SOURCES aravis_camera.cc gvcp_monitor_probe.cc udp_stream_socket.cc
  DEPENDS base drivers geometry
  LIBS nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE_LIBS PkgConfig::ARAVIS)
