#pragma once
// The simulated cell in-process, without sockets: the drivers' interfaces (drivers/camera.h, robot.h,
// axis.h) over a World on a running (scaled) clock, for unit tests and for a scancelld that runs a whole
// simulated cell in one process (driver "simulated" in config, see config/README.md).
//
// The robot, the turntable and the stage are the real drivers over in-memory transports: drivers/abb's
// AbbRobot over in-process pipes to the simulated controller (an AbbLinkServer that does not listen on TCP,
// in_process_scanlink_transport.h), drivers/modbus' ModbusAxis over an in-memory register bus onto the
// world's simulated drives (in_memory_register_bus.h). The camera keeps the real driver's semantics against
// scancell-sim, so a job cannot tell them apart:
//  - camera (as drivers/aravis): configure with read-back and warnings, software trigger and free run into
//    a bounded queue, frames rendered by the world at their mid-exposure time, the laser and light outputs,
//    frame counters.
// Host times: a world time t is host time host_time_s(t) = the steady-clock instant the world clock reaches
// t. Controller and camera clocks keep their own offset and drift (the world's), as on the real links; the
// robot's driver maps the controller's clock with its ClockMapper, as over TCP.
//
// Faults (InProcessCell::apply_fault, the vocabulary of scancell-sim where it applies, simulators/README.md):
//  robot, turntable, stage, camera: drop_link, link_down / link_up, reply_delay (ms), drop_replies (count);
//  robot: unreachable_target, motors_off / motors_on, controller_error (rapid_error), restart (clock_s),
//         half_open / half_open_end;
//  turntable, stage: alarm (code), clear_alarm, power_cycle, corrupt_replies (count, form: corrupt_reply.h);
//  camera: disappear / reappear (the same as link_down + drop / link_up), packet_loss (ratio per packet).
// A dropped link ends what waits on it at once with DeviceError(link_lost) (a running robot move is stopped
// by the controller, without MOTION_DONE, as abb-link.md says; an axis drive keeps going, as a Modbus drive
// does, until the driver's quick stop gets through). The robot then reconnects in the background (as
// drivers/abb does), the camera stays in `fault` until connect() (the daemon's supervisor reconnects); an
// axis reopens its link at the next request, as the Modbus driver does, and quick-stops a move it abandoned
// before anything else.

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "drivers/axis.h"
#include "drivers/camera.h"
#include "drivers/driver_registry.h"
#include "drivers/robot.h"
#include "simulators/scene_config.h"
#include "simulators/world.h"
#include "simulators/world_clock.h"

namespace scancell::simulators {

class InProcessLink;
class AbbLinkServer;

// The simulated robot's own keys, handed to AbbRobotOptions (the rest are the abb driver's defaults).
struct InProcessRobotOptions {
  // The driver's own limits, checked before the controller sees a move (as drivers/abb).
  double max_speed_mm_s = 500.0;
  int history_samples = 30000;  // pose-stream samples kept
  void Check() const;           // throws std::invalid_argument naming the field
};

// The simulated axis' own keys, handed to ModbusAxisOptions (the rest comes from the scene).
struct InProcessAxisOptions {
  int tolerance_pulses = 2;        // |feedback − target| for "done"
  int poll_interval_ms = 2;        // status polling while a move runs (host time)
  int start_timeout_ms = 200;      // a triggered move that shows no start within this fails (host time)
  int ramp_ms_per_1000_rpm = 200;  // acceleration and deceleration ramps, the drive's unit
  double max_speed = 90.0;         // °/s or mm/s
  void Check() const;
};

struct InProcessCameraOptions {
  int queue_frames = 8;                 // complete frames waiting for wait_frame(); the oldest is dropped past this
  double default_frame_rate_hz = 25.0;  // world frames per second when the settings leave it to the camera
  int packet_size_bytes =
      1500;  // GVSP packet size for the packet-loss model (a frame needs width·height/payload packets)
  void Check() const;
};

// One simulated cell: a running world clock, the world and a fault-injectable link per device. Devices
// made by it share it (and keep it alive).
class InProcessCell : public std::enable_shared_from_this<InProcessCell> {
 public:
  // Throws std::invalid_argument for a time scale outside (0, 1000] or a bad scene.
  static std::shared_ptr<InProcessCell> create(const SceneConfig& scene, double time_scale);
  ~InProcessCell();
  InProcessCell(const InProcessCell&) = delete;
  InProcessCell& operator=(const InProcessCell&) = delete;

  World& world() { return *world_; }
  const WorldClock& clock() const { return clock_; }
  // Host monotonic seconds (drivers::host_monotonic_s) at which the world clock shows world_s, and back.
  double host_time_s(double world_s) const;
  double world_time_s(double host_s) const;

  std::unique_ptr<drivers::Robot> make_robot(const std::string& name, const InProcessRobotOptions& options = {});
  // The turntable (degrees, the scene's gear) or the stage (millimetres, the scene's lead screw).
  std::unique_ptr<drivers::Axis> make_turntable(const std::string& name, const InProcessAxisOptions& options = {});
  std::unique_ptr<drivers::Axis> make_stage(const std::string& name, const InProcessAxisOptions& options = {});
  std::unique_ptr<drivers::Camera> make_camera(const std::string& name, const InProcessCameraOptions& options = {});

  // Applies a fault now (device "robot", "turntable", "stage", "camera"; kinds above; parameters as for
  // scancell-sim). Returns an empty string, or why it cannot be applied.
  std::string apply_fault(const std::string& device, const std::string& kind,
                          const nlohmann::json& parameters = nlohmann::json::object());

 private:
  InProcessCell(const SceneConfig& scene, double time_scale);
  std::unique_ptr<drivers::Axis> make_axis(const std::string& name, bool turntable,
                                           const InProcessAxisOptions& options);
  // Within apply_fault()'s try (it may throw std::invalid_argument for a bad parameter).
  std::string apply_robot_fault(const std::string& kind, const nlohmann::json& parameters);

  WorldClock clock_;
  std::unique_ptr<World> world_;
  std::unique_ptr<InProcessLink> turntable_link_, stage_link_, camera_link_;
  std::unique_ptr<AbbLinkServer> controller_;  // the robot's controller, pipes only; destroyed before the world
};

// Adds the driver "simulated" for the camera, the robot and both axes. All devices made through one
// registry share one in-process cell, made by the first of them from its settings:
//   {"driver": "simulated", "scene": "path/to/scene.json" (default: the built-in scene, which is
//    config/simulated-scene.json; a relative path is relative to the daemon's working directory),
//    "time_scale": 4.0 (default: the scene's), …the device's own keys (InProcess*Options, snake case)}
// A later device that names another scene or time scale is refused (std::invalid_argument); one that
// leaves them out joins the world made first. The axis' kind is taken from the device's name: "turntable"
// is the table, "stage" the stage.
// `cell_out`, when given, receives the cell once it is made (tests inject faults through it).
void register_simulated_drivers(drivers::DriverRegistry& registry,
                                std::shared_ptr<std::shared_ptr<InProcessCell>> cell_out = nullptr);

}  // namespace scancell::simulators
