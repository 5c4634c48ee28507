#pragma once
// The whole simulated cell behind its device faces: the world on one (scaled) clock, the ABB link on two
// TCP ports, a Modbus TCP server per axis (turntable, stage), the GigE Vision camera, fault injection (from
// the scene's schedule, the command line, or live through a small control endpoint) and ground truth.
//
// Control endpoint: one JSON object per line over TCP on loopback, answered by one line:
//   {"device": "robot", "kind": "drop_link"}            → {"ok": true}
//   {"command": "time"}                                  → {"ok": true, "world_time_s": 12.3}
//   {"command": "ports"}                                 → {"ok": true, "ports": {...}}
//   {"command": "ground_truth"}                          → {"ok": true, "ground_truth": {...}}
//   {"command": "ground_truth", "directory": "/tmp/x"}   → writes ground_truth.json and the PLY files there
// Faults (device: kinds, parameters): see apply_fault() in simulated_cell.cc and simulators/README.md.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "simulators/abb_link_server.h"
#include "simulators/gige_camera.h"
#include "simulators/modbus_axis_server.h"
#include "simulators/scene_config.h"
#include "simulators/world.h"
#include "simulators/world_clock.h"

namespace scancell::simulators {

struct CellOptions {
  SceneConfig scene;
  std::string address = "127.0.0.1";  // ABB, Modbus and control servers
  std::uint16_t abb_command_port = 5000;
  std::uint16_t abb_stream_port = 5001;
  std::uint16_t turntable_port = 1502;
  std::uint16_t stage_port = 1503;
  std::uint16_t control_port = 1504;  // 0 = any free port
  bool camera = true;
  GigeCameraOptions camera_options;
  // Faults from the command line, added to the scene's schedule.
  std::vector<FaultEvent> faults;
};

class SimulatedCell {
 public:
  // Starts everything; throws (std::runtime_error, std::invalid_argument) naming what failed.
  explicit SimulatedCell(const CellOptions& options);
  ~SimulatedCell();
  SimulatedCell(const SimulatedCell&) = delete;
  SimulatedCell& operator=(const SimulatedCell&) = delete;

  World& world() { return *world_; }
  const WorldClock& clock() const { return *clock_; }
  // The bound ports and the camera's address and id, as JSON.
  Json ports() const;
  // Applies a fault now; returns an empty string, or why it cannot be applied.
  std::string apply_fault(const FaultEvent& fault);
  SimulatedGigeCamera* camera() { return camera_.get(); }
  AbbLinkServer& abb_link() { return *abb_; }

 private:
  void run_schedule();
  void run_control();
  std::string handle_control_line(const std::string& line);

  CellOptions options_;
  std::unique_ptr<WorldClock> clock_;
  std::unique_ptr<World> world_;
  std::unique_ptr<AbbLinkServer> abb_;
  std::unique_ptr<ModbusAxisServer> turntable_server_;
  std::unique_ptr<ModbusAxisServer> stage_server_;
  std::unique_ptr<SimulatedGigeCamera> camera_;
  int control_fd_ = -1;
  std::uint16_t control_port_ = 0;
  std::atomic<bool> stopping_{false};
  std::thread control_thread_;
  std::mutex schedule_mutex_;
  std::condition_variable schedule_wake_;
  std::vector<FaultEvent> schedule_;  // sorted by at_s
  std::thread schedule_thread_;
};

// Parses a command-line fault "AT_S:DEVICE:KIND[:key=value,...]", e.g. "5:robot:drop_link" or
// "2.5:turntable:exception:code=6,count=3". Throws std::invalid_argument.
FaultEvent parse_fault(const std::string& text);

}  // namespace scancell::simulators
