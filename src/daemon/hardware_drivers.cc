#include "daemon/hardware_drivers.h"

#include <nlohmann/json.hpp>

#include "drivers/abb/abb_robot.h"
#include "drivers/aravis/aravis_camera.h"
#include "drivers/modbus/modbus_axis.h"

namespace scancell::daemon {

void register_hardware_drivers(drivers::DriverRegistry& registry) {
  registry.add_camera_driver("aravis", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<drivers::aravis::AravisCamera>(name,
                                                           drivers::aravis::AravisCameraOptions::from_json(settings));
  });
  registry.add_robot_driver("abb", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<drivers::abb::AbbRobot>(name, drivers::abb::AbbRobotOptions::from_json(settings));
  });
  registry.add_axis_driver("modbus", [](const std::string& name, const nlohmann::json& settings) {
    return std::make_unique<drivers::modbus::ModbusAxis>(name, drivers::modbus::ModbusAxisOptions::from_json(settings));
  });
}

}  // namespace scancell::daemon
