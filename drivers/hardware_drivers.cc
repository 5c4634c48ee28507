#include <nlohmann/json.hpp>

#include "drivers/abb/abb_robot.h"
#include "drivers/aravis/aravis_camera.h"
#include "drivers/driver_registry.h"
#include "drivers/modbus/modbus_axis.h"

namespace scancell::drivers {

// The real drivers: "aravis" (camera), "abb" (robot), "modbus" (turntable and stage).
void register_hardware_drivers(DriverRegistry& registry) {
  registry.add_camera_driver("aravis", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<aravis::AravisCamera>(name, aravis::AravisCameraOptions::from_json(settings));
  });
  registry.add_robot_driver("abb", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<abb::AbbRobot>(name, abb::AbbRobotOptions::from_json(settings));
  });
  registry.add_axis_driver("modbus", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<modbus::ModbusAxis>(name, modbus::ModbusAxisOptions::from_json(settings));
  });
}

}  // namespace scancell::drivers
