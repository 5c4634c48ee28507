#include "simulators/in_process_scanlink_transport.h"

#include <stdexcept>

#include "drivers/device_error.h"

namespace scancell::simulators {

std::string InProcessScanlinkTransport::label(drivers::abb::ScanlinkPort port) const {
  return port == drivers::abb::ScanlinkPort::command ? "in-process command port" : "in-process stream port";
}

int InProcessScanlinkTransport::open(drivers::abb::ScanlinkPort port, const std::string& device,
                                     drivers::Deadline /*deadline: a pipe opens at once*/) {
  try {
    return controller_.open_pipe(port);
  } catch (const std::runtime_error& error) {
    throw drivers::DeviceError(device, drivers::DeviceErrorKind::link_lost, label(port) + ": " + error.what());
  }
}

}  // namespace scancell::simulators
