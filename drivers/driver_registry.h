#pragma once
// Picks a device implementation by the config string `devices.<device>.driver` ("simulated", "aravis",
// "abb", "modbus"), in the manner of ros2_control's hardware interfaces: the daemon owns one registry,
// daemon::register_hardware_drivers() (src/daemon/hardware_drivers.h) adds the real drivers, the simulators
// add "simulated" (the interfaces know neither), and make_*() passes the rest of the device's JSON object to the
// factory, which checks it and throws std::invalid_argument naming the key on a bad value.

#include <functional>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "drivers/axis.h"
#include "drivers/camera.h"
#include "drivers/robot.h"

namespace scancell::drivers {

class DriverRegistry {
 public:
  // A factory gets the device's name ("turntable") and its settings (the device's JSON object without
  // "driver"). It must not touch the device: connecting is the daemon's call.
  using CameraFactory =
      std::function<std::unique_ptr<Camera>(const std::string& device_name, const nlohmann::json& settings)>;
  using RobotFactory =
      std::function<std::unique_ptr<Robot>(const std::string& device_name, const nlohmann::json& settings)>;
  using AxisFactory =
      std::function<std::unique_ptr<Axis>(const std::string& device_name, const nlohmann::json& settings)>;

  // Throws std::invalid_argument when a factory of that kind and driver name exists already.
  void add_camera_driver(const std::string& driver, CameraFactory factory);
  void add_robot_driver(const std::string& driver, RobotFactory factory);
  void add_axis_driver(const std::string& driver, AxisFactory factory);

  // `device_config` is the device's whole JSON object, e.g. {"driver": "modbus", "host": "…", …}; a missing
  // "driver" means "simulated". Throws std::invalid_argument for an unknown driver (naming the known ones)
  // or bad settings.
  std::unique_ptr<Camera> make_camera(const std::string& device_name, const nlohmann::json& device_config) const;
  std::unique_ptr<Robot> make_robot(const std::string& device_name, const nlohmann::json& device_config) const;
  std::unique_ptr<Axis> make_axis(const std::string& device_name, const nlohmann::json& device_config) const;

  std::vector<std::string> axis_drivers() const;

 private:
  std::map<std::string, CameraFactory> cameras_;
  std::map<std::string, RobotFactory> robots_;
  std::map<std::string, AxisFactory> axes_;
};

}  // namespace scancell::drivers
