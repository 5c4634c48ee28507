#pragma once
// What every device has: a name, a connection with a deadline, and a state the daemon can show.
// The daemon (not the driver) decides when to connect and reconnect; a driver reconnects on its own only
// where its issue says so, and never moves anything after a reconnect before it has read the state again.

#include <cstdint>
#include <string>

#include "drivers/host_clock.h"

namespace scancell::drivers {

enum class DeviceState {
  disconnected,  // not connected (never, or after disconnect())
  connecting,    // connect() or a reconnect is in progress
  ready,         // connected and idle
  busy,          // connected, moving or streaming
  fault,         // connected but in an alarm/error state, or the link was lost; see state_detail()
};

const char* device_state_name(DeviceState state);

// Identifies an accepted robot or axis move until it is waited for.
using MoveId = std::uint64_t;

class Device {
 public:
  virtual ~Device() = default;
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  // The configured name ("camera", "robot", "turntable", "stage"), used in every DeviceError.
  const std::string& name() const { return name_; }

  // Opens the link and reads (and checks) the device's state. Throws DeviceError (link_lost, timeout,
  // configuration) when the device cannot be used; may be called again after a failure or a lost link.
  virtual void connect(Deadline deadline) = 0;
  // Stops what the device is doing where that is possible without blocking long, and closes the link.
  virtual void disconnect() = 0;
  virtual DeviceState state() const = 0;
  // One line for people: the last fault, the peer's identity, … (empty when there is nothing to say).
  virtual std::string state_detail() const = 0;

 protected:
  explicit Device(std::string name) : name_(std::move(name)) {}

 private:
  std::string name_;
};

}  // namespace scancell::drivers
