#include "drivers/driver_registry.h"

#include "base/settings_reader.h"

#include <stdexcept>

#include <nlohmann/json.hpp>

namespace scancell::drivers {
namespace {

template <typename Factory>
void add(std::map<std::string, Factory>& factories, const char* kind, const std::string& driver, Factory factory) {
  if (driver.empty()) throw std::invalid_argument(std::string(kind) + " driver name is empty");
  if (!factory) throw std::invalid_argument(std::string(kind) + " driver '" + driver + "' has no factory");
  if (!factories.emplace(driver, std::move(factory)).second) {
    throw std::invalid_argument(std::string(kind) + " driver '" + driver + "' is registered twice");
  }
}

template <typename Factory>
std::vector<std::string> names(const std::map<std::string, Factory>& factories) {
  std::vector<std::string> result;
  for (const auto& [name, factory] : factories) result.push_back(name);
  return result;
}

template <typename Factory>
auto make(const std::map<std::string, Factory>& factories, const std::string& device_name,
          const nlohmann::json& device_config) {
  if (!device_config.is_object()) {
    throw std::invalid_argument("devices." + device_name + " must be a JSON object");
  }
  std::string driver = "simulated";
  if (auto it = device_config.find("driver"); it != device_config.end()) {
    if (!it->is_string()) throw std::invalid_argument("devices." + device_name + ".driver must be a string");
    driver = it->get<std::string>();
  }
  auto factory = factories.find(driver);
  if (factory == factories.end()) {
    std::string known;
    for (const auto& [name, f] : factories) known += (known.empty() ? "" : ", ") + name;
    throw std::invalid_argument("devices." + device_name + ".driver = \"" + driver +
                                "\" is not a known driver (known: " + (known.empty() ? "none" : known) + ")");
  }
  nlohmann::json settings = device_config;
  settings.erase("driver");
  try {
    return factory->second(device_name, settings);
  } catch (const base::SettingsError& error) {
    throw error.nested_in("devices." + device_name);
  } catch (const std::invalid_argument& error) {
    throw std::invalid_argument("devices." + device_name + ": " + error.what());
  }
}

}  // namespace

void DriverRegistry::add_camera_driver(const std::string& driver, CameraFactory factory) {
  add(cameras_, "camera", driver, std::move(factory));
}
void DriverRegistry::add_robot_driver(const std::string& driver, RobotFactory factory) {
  add(robots_, "robot", driver, std::move(factory));
}
void DriverRegistry::add_axis_driver(const std::string& driver, AxisFactory factory) {
  add(axes_, "axis", driver, std::move(factory));
}

std::unique_ptr<Camera> DriverRegistry::make_camera(const std::string& device_name,
                                                    const nlohmann::json& device_config) const {
  return make(cameras_, device_name, device_config);
}
std::unique_ptr<Robot> DriverRegistry::make_robot(const std::string& device_name,
                                                  const nlohmann::json& device_config) const {
  return make(robots_, device_name, device_config);
}
std::unique_ptr<Axis> DriverRegistry::make_axis(const std::string& device_name,
                                                const nlohmann::json& device_config) const {
  return make(axes_, device_name, device_config);
}

std::vector<std::string> DriverRegistry::axis_drivers() const { return names(axes_); }

}  // namespace scancell::drivers
