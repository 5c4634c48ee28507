// scancell-sim: the simulated cell on loopback (issue 5). With no arguments it serves the default scene on
// its default ports and prints them: ABB link 5000/5001, Modbus TCP 1502 (turntable) and 1503 (stage)
// (Modbus' own 502 needs root), control 1504, and the GigE Vision camera on 127.0.0.1:3956.

#include <arv.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "simulators/simulated_cell.h"

namespace {

volatile std::sig_atomic_t stop_requested = 0;
void on_signal(int) { stop_requested = 1; }

const char* const kUsage = R"(usage: scancell-sim [options]
  --scene FILE             scene JSON (default: the built-in default scene = config/simulated-scene.json)
  --time-scale S           world seconds per wall second (overrides the scene; default 1.0)
  --seed N                 random seed (overrides the scene)
  --address A              address of the ABB, Modbus and control servers (default 127.0.0.1)
  --abb-command-port N     ABB link command port (default 5000; 0 = any free port)
  --abb-stream-port N      ABB link stream port (default 5001)
  --turntable-port N       Modbus TCP port of the turntable drive (default 1502)
  --stage-port N           Modbus TCP port of the calibration stage drive (default 1503)
  --control-port N         fault/ground-truth control endpoint (default 1504)
  --camera-interface A     interface or address of the GigE Vision camera (default 127.0.0.1)
  --camera-serial S        camera serial (default SIM01; the device id is Aravis-Fake-<serial>)
  --no-camera              run without the camera
  --ports-file FILE        write the bound ports as JSON once everything listens
  --ground-truth DIR       write ground_truth.json (and the surfaces as PLY) at start
  --fault AT:DEVICE:KIND[:k=v,...]  schedule a fault (world seconds), e.g. 5:robot:drop_link, repeatable
)";

std::uint16_t parse_port(const std::string& text, const std::string& option) {
  try {
    const long value = std::stol(text);
    if (value >= 0 && value <= 65535) return static_cast<std::uint16_t>(value);
  } catch (const std::exception&) {
  }
  throw std::invalid_argument(option + ": '" + text + "' is not a port (0..65535)");
}

}  // namespace

int main(int argc, char** argv) {
  using namespace scancell::simulators;
  std::vector<std::string> args(argv + 1, argv + argc);
  CellOptions options;
  std::string ports_file, ground_truth_dir, scene_file;
  double time_scale = 0.0;
  long long seed = -1;
  std::vector<std::string> faults;
  try {
    for (std::size_t i = 0; i < args.size(); ++i) {
      const std::string& option = args[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= args.size()) throw std::invalid_argument(option + " needs a value");
        return args[++i];
      };
      if (option == "--help" || option == "-h") {
        std::cout << kUsage;
        return 0;
      } else if (option == "--scene") scene_file = value();
      else if (option == "--time-scale") time_scale = std::stod(value());
      else if (option == "--seed") seed = std::stoll(value());
      else if (option == "--address") options.address = value();
      else if (option == "--abb-command-port") options.abb_command_port = parse_port(value(), option);
      else if (option == "--abb-stream-port") options.abb_stream_port = parse_port(value(), option);
      else if (option == "--turntable-port") options.turntable_port = parse_port(value(), option);
      else if (option == "--stage-port") options.stage_port = parse_port(value(), option);
      else if (option == "--control-port") options.control_port = parse_port(value(), option);
      else if (option == "--camera-interface") options.camera_options.interface = value();
      else if (option == "--camera-serial") options.camera_options.serial = value();
      else if (option == "--no-camera") options.camera = false;
      else if (option == "--ports-file") ports_file = value();
      else if (option == "--ground-truth") ground_truth_dir = value();
      else if (option == "--fault") faults.push_back(value());
      else throw std::invalid_argument("unknown option '" + option + "' (see --help)");
    }
    options.scene = scene_file.empty() ? SceneConfig() : SceneConfig::load(scene_file);
    if (time_scale != 0.0) options.scene.time_scale = time_scale;
    if (seed >= 0) {
      options.scene.seed = static_cast<std::uint64_t>(seed);
      options.scene.robot.seed = options.scene.seed;
      options.scene.stripe.seed = options.scene.seed + 1;
    }
    if (!scene_file.empty()) {
      // The scene's ports apply unless the command line names others.
      auto given = [&](const char* name) { return std::find(args.begin(), args.end(), name) != args.end(); };
      if (!given("--abb-command-port")) options.abb_command_port = options.scene.abb_command_port;
      if (!given("--abb-stream-port")) options.abb_stream_port = options.scene.abb_stream_port;
      if (!given("--turntable-port")) options.turntable_port = options.scene.turntable.port;
      if (!given("--stage-port")) options.stage_port = options.scene.stage.port;
      if (!given("--camera-interface")) options.camera_options.interface = options.scene.camera.interface_address;
      if (!given("--camera-serial")) options.camera_options.serial = options.scene.camera.serial;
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
              << (options.camera ? ", camera " + options.camera_options.interface + ":3956" : std::string(", no camera"))
              << "; time scale " << cell.clock().time_scale() << std::endl;
    while (!stop_requested) ::usleep(50000);
  } catch (const std::exception& error) {
    std::cerr << "scancell-sim: " << error.what() << "\n";
    status = 1;
  }
  arv_shutdown();
  return status;
}
