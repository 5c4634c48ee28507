#include "drivers/driver_registry.h"

namespace scancell::drivers {

// The real drivers ("aravis", "abb", "modbus") register here as they land (issue 6); until then the
// registry knows only what other layers add (the simulators' "simulated").
void register_hardware_drivers(DriverRegistry& /*registry*/) {}

}  // namespace scancell::drivers
