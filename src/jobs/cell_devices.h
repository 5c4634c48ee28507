#pragma once
// The cell's four devices as the jobs see them (through the drivers' interfaces only), with the one
// operation every job needs on cancel, on a failure and at shutdown: stop everything that moves, now.

#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "drivers/axis.h"
#include "drivers/camera.h"
#include "drivers/robot.h"

namespace scancell::jobs {

struct CellDevices {
  std::unique_ptr<drivers::Camera> camera;
  std::unique_ptr<drivers::Robot> robot;
  std::unique_ptr<drivers::Axis> turntable;
  std::unique_ptr<drivers::Axis> stage;

  // Stops the robot and both axes, each with its own short deadline; a device that cannot be reached is
  // skipped (its controller stops on a lost link). Never throws. Returns what could not be stopped.
  std::string stop_motion() noexcept;

  // {"camera": {"driver"?, "state", "detail"}, …} for devices.status.
  nlohmann::json status() const;

  // Throws DeviceError(not_connected) naming the first of `names` ("camera", "robot", "turntable", "stage")
  // that is missing or not ready.
  void require_ready(std::initializer_list<const char*> names) const;
};

}  // namespace scancell::jobs
