#pragma once
// The real drivers in the daemon's registry: "aravis" (camera), "abb" (robot), "modbus" (turntable and
// stage). Here, in the daemon that wires devices from config, because it is the one place that depends on
// every hardware driver (drivers/abb, drivers/modbus, drivers/aravis); jobs see only drivers/' interfaces.

#include "drivers/driver_registry.h"

namespace scancell::daemon {

void register_hardware_drivers(drivers::DriverRegistry& registry);

}  // namespace scancell::daemon
