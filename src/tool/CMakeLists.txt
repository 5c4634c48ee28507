# scancell-tool: every algorithm on files, offline. Each subcommand lives in its own file and is listed
# in tool_commands.cc.
scancell_add_executable(NAME scancell-tool LAYER tool
  SOURCES scancell_tool_main.cc tool_commands.cc tool_arguments.cc
          calibrate_tcp_command.cc calibrate_turntable_command.cc fit_sphere_command.cc reconstruct_command.cc
          image_file.cc output_file.cc stripe_command.cc calibrate_scanner_command.cc triangulate_command.cc
          preview_command.cc
  DEPENDS geometry optics calib scan report
  LIBS nlohmann_json::nlohmann_json opencv_core opencv_imgcodecs CLI11::CLI11)
install(TARGETS scancell-tool RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
