#include "drivers/device_error.h"

#include "drivers/device.h"

namespace scancell::drivers {

const char* device_error_kind_name(DeviceErrorKind kind) {
  switch (kind) {
    case DeviceErrorKind::timeout:
      return "timeout";
    case DeviceErrorKind::link_lost:
      return "link_lost";
    case DeviceErrorKind::refused:
      return "refused";
    case DeviceErrorKind::alarm:
      return "alarm";
    case DeviceErrorKind::motion_failed:
      return "motion_failed";
    case DeviceErrorKind::protocol:
      return "protocol";
    case DeviceErrorKind::not_connected:
      return "not_connected";
    case DeviceErrorKind::configuration:
      return "configuration";
  }
  return "unknown";
}

DeviceError::DeviceError(std::string device, DeviceErrorKind kind, const std::string& message, int code)
    : std::runtime_error(device + ": " + device_error_kind_name(kind) + ": " + message),
      device_(std::move(device)),
      kind_(kind),
      code_(code) {}

const char* device_state_name(DeviceState state) {
  switch (state) {
    case DeviceState::disconnected:
      return "disconnected";
    case DeviceState::connecting:
      return "connecting";
    case DeviceState::ready:
      return "ready";
    case DeviceState::busy:
      return "busy";
    case DeviceState::fault:
      return "fault";
  }
  return "unknown";
}

}  // namespace scancell::drivers
