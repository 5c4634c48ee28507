// scancell-sim: the simulated cell on loopback (issue 5). With no arguments it serves the default scene on
// its default ports and prints them: ABB link 5000/5001, Modbus TCP 1502 (turntable) and 1503 (stage)
// (Modbus' own 502 needs root), control 1504, and the GigE Vision camera on 127.0.0.1:3956.

#include <arv.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "simulators/simulated_cell.h"

namespace {

volatile std::sig_atomic_t stop_requested = 0;
void on_signal(int) { stop_requested = 1; }

}  // namespace

int main(int argc, char** argv) {
  using namespace scancell::simulators;
  CellOptions options;
  std::string ports_file, ground_truth_dir, scene_file;
  std::optional<double> time_scale;
  std::optional<std::uint64_t> seed;
  std::vector<std::string> faults;
  // The command line (CLI11): --help prints it; a bad value or unknown option exits 2 naming it.
  CLI::App app{"scancell-sim: the simulated cell on loopback (ABB link, Modbus drives, GigE Vision camera)",
               "scancell-sim"};
  app.add_option("--scene", scene_file, "scene JSON (default: the built-in scene = config/simulated-scene.json)")
      ->option_text("FILE");
  app.add_option("--time-scale", time_scale, "world seconds per wall second (overrides the scene; default 1.0)")
      ->option_text("S")
      ->check(CLI::PositiveNumber);
  app.add_option("--seed", seed, "random seed (overrides the scene)")->option_text("N");
  app.add_option("--address", options.address, "address of the ABB, Modbus and control servers (default 127.0.0.1)")
      ->option_text("A");
  const CLI::Range port_range(0, 65535);
  auto* abb_command_port = app.add_option("--abb-command-port", options.abb_command_port,
                                          "ABB link command port (default 5000; 0 = any free port)")
                               ->option_text("N")
                               ->check(port_range);
  auto* abb_stream_port =
      app.add_option("--abb-stream-port", options.abb_stream_port, "ABB link stream port (default 5001)")
          ->option_text("N")
          ->check(port_range);
  auto* turntable_port = app.add_option("--turntable-port", options.turntable_port,
                                        "Modbus TCP port of the turntable drive (default 1502)")
                             ->option_text("N")
                             ->check(port_range);
  auto* stage_port = app.add_option("--stage-port", options.stage_port,
                                    "Modbus TCP port of the calibration stage drive (default 1503)")
                         ->option_text("N")
                         ->check(port_range);
  app.add_option("--control-port", options.control_port, "fault/ground-truth control endpoint (default 1504)")
      ->option_text("N")
      ->check(port_range);
  auto* camera_interface = app.add_option("--camera-interface", options.camera_options.interface,
                                          "interface or address of the GigE Vision camera (default 127.0.0.1)")
                               ->option_text("A");
  auto* camera_serial = app.add_option("--camera-serial", options.camera_options.serial,
                                       "camera serial (default SIM01; the device id is Aravis-Fake-<serial>)")
                            ->option_text("S");
  bool no_camera = false;
  app.add_flag("--no-camera", no_camera, "run without the camera");
  app.add_option("--ports-file", ports_file, "write the bound ports as JSON once everything listens")
      ->option_text("FILE");
  app.add_option("--ground-truth", ground_truth_dir, "write ground_truth.json (and the surfaces as PLY) at start")
      ->option_text("DIR");
  app.add_option("--fault", faults, "schedule a fault (world seconds), e.g. 5:robot:drop_link; repeatable")
      ->option_text("AT:DEVICE:KIND[:k=v,...]");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error) == 0 ? 0 : 2;
  }
  try {
    if (no_camera) options.camera = false;
    options.scene = scene_file.empty() ? SceneConfig() : SceneConfig::load(scene_file);
    if (time_scale) options.scene.time_scale = *time_scale;
    if (seed) {
      options.scene.seed = *seed;
      options.scene.robot.seed = options.scene.seed;
      options.scene.stripe.seed = options.scene.seed + 1;
    }
    if (!scene_file.empty()) {
      // The scene's ports apply unless the command line names others.
      if (abb_command_port->count() == 0) options.abb_command_port = options.scene.abb_command_port;
      if (abb_stream_port->count() == 0) options.abb_stream_port = options.scene.abb_stream_port;
      if (turntable_port->count() == 0) options.turntable_port = options.scene.turntable.port;
      if (stage_port->count() == 0) options.stage_port = options.scene.stage.port;
      if (camera_interface->count() == 0) options.camera_options.interface = options.scene.camera.interface_address;
      if (camera_serial->count() == 0) options.camera_options.serial = options.scene.camera.serial;
    }
    for (const std::string& fault : faults) options.faults.push_back(parse_fault(fault));
  } catch (const std::exception& error) {
    std::cerr << "scancell-sim: " << error.what() << "\n";
    return 2;
  }

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::signal(SIGPIPE, SIG_IGN);
  int status = 0;
  try {
    SimulatedCell cell(options);
    if (!ground_truth_dir.empty()) cell.world().write_ground_truth(ground_truth_dir, cell.clock().now_s());
    const Json ports = cell.ports();
    if (!ports_file.empty()) {
      const std::string temporary = ports_file + ".tmp";
      std::ofstream(temporary) << ports.dump() << "\n";
      std::rename(temporary.c_str(), ports_file.c_str());  // readers never see half a file
    }
    std::cout << ports.dump() << std::endl;
    std::cerr << "scancell-sim: serving; ABB link " << ports["abb_command"] << "/" << ports["abb_stream"]
              << ", Modbus turntable " << ports["turntable_modbus"] << ", stage " << ports["stage_modbus"]
              << ", control " << ports["control"]
              << (options.camera ? ", camera " + options.camera_options.interface + ":3956"
                                 : std::string(", no camera"))
              << "; time scale " << cell.clock().time_scale() << std::endl;
    while (!stop_requested) ::usleep(50000);
  } catch (const std::exception& error) {
    std::cerr << "scancell-sim: " << error.what() << "\n";
    status = 1;
  }
  arv_shutdown();
  return status;
}
