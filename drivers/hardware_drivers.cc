#include <nlohmann/json.hpp>

#include "drivers/abb/abb_robot.h"
#include "drivers/driver_registry.h"

namespace scancell::drivers {

// The real drivers. "aravis" (camera) and "modbus" (axes) register here as they land (issue 6).
void register_hardware_drivers(DriverRegistry& registry) {
  registry.add_robot_driver("abb", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<abb::AbbRobot>(name, abb::AbbRobotOptions::from_json(settings));
  });
}

}  // namespace scancell::drivers
