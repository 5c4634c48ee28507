#pragma once
// The one exception type every driver throws for a device fault. It names the device and says what kind
// of fault it was, so a job can decide (retry after link_lost, stop the job on alarm, report refused) without
// parsing messages. Programming errors and bad settings still throw std::invalid_argument.

#include <stdexcept>
#include <string>

namespace scancell::drivers {

enum class DeviceErrorKind {
  timeout,        // a request got no reply before its deadline (the link may still be up)
  link_lost,      // the connection dropped or could not be opened
  refused,        // the device answered and refused the request (busy, out of limits, bad value)
  alarm,          // the device reports an alarm or a controller error; it has stopped
  motion_failed,  // an accepted move ended without reaching its target (not on request)
  protocol,       // a reply that breaks the protocol (bad frame, wrong size, unexpected value)
  not_connected,  // a request on a device that is not connected
  configuration,  // the device does not match the configuration (pulses per revolution, gear, feature)
};

// "timeout", "link_lost", … (the enumerator's name).
const char* device_error_kind_name(DeviceErrorKind kind);

class DeviceError : public std::runtime_error {
 public:
  // `device` is the device's configured name ("camera", "robot", "turntable", "stage"); `code` is the
  // device's own number for the fault where it has one (ABB status, Modbus exception, alarm code), else 0.
  DeviceError(std::string device, DeviceErrorKind kind, const std::string& message, int code = 0);

  const std::string& device() const { return device_; }
  DeviceErrorKind kind() const { return kind_; }
  int code() const { return code_; }

 private:
  std::string device_;
  DeviceErrorKind kind_;
  int code_;
};

}  // namespace scancell::drivers
