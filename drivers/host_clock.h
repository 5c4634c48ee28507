#pragma once
// Time on the host: every device time stamp is mapped to the host's monotonic clock (CLOCK_MONOTONIC, as
// std::chrono::steady_clock on Linux) in seconds, and every blocking driver call takes a deadline on it.

#include <chrono>

namespace scancell::drivers {

using HostClock = std::chrono::steady_clock;
// The instant by which a blocking call returns or throws DeviceError(timeout).
using Deadline = HostClock::time_point;

inline Deadline deadline_in(std::chrono::milliseconds budget) { return HostClock::now() + budget; }

// Seconds on the host's monotonic clock; the time base of geometry::TimedPose::time_s and Frame times.
inline double host_monotonic_s() { return std::chrono::duration<double>(HostClock::now().time_since_epoch()).count(); }

inline double seconds_until(Deadline deadline) {
  return std::chrono::duration<double>(deadline - HostClock::now()).count();
}

}  // namespace scancell::drivers
