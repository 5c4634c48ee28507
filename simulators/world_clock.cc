#include "simulators/world_clock.h"

#include <stdexcept>
#include <string>

namespace scancell::simulators {

WorldClock::WorldClock(double time_scale) : WorldClock(time_scale, false) {}

WorldClock::WorldClock(double time_scale, bool manual)
    : time_scale_(time_scale), manual_(manual), start_(std::chrono::steady_clock::now()) {
  if (!(time_scale > 0.0 && time_scale <= 1000.0)) {
    throw std::invalid_argument("world clock: time_scale " + std::to_string(time_scale) + " is outside (0, 1000]");
  }
}

WorldClock WorldClock::manual() { return WorldClock(1.0, true); }

WorldClock::WorldClock(WorldClock&& other) noexcept
    : time_scale_(other.time_scale_),
      manual_(other.manual_),
      start_(other.start_),
      manual_time_s_(other.manual_time_s_.load()) {}

double WorldClock::now_s() const {
  if (manual_) return manual_time_s_.load();
  const std::chrono::duration<double> wall = std::chrono::steady_clock::now() - start_;
  return wall.count() * time_scale_;
}

void WorldClock::advance(double world_s) {
  if (!manual_) throw std::logic_error("world clock: advance() on a clock that follows the wall clock");
  if (!(world_s >= 0.0)) throw std::invalid_argument("world clock: cannot advance by a negative time");
  double expected = manual_time_s_.load();
  while (!manual_time_s_.compare_exchange_weak(expected, expected + world_s)) {
  }
}

std::chrono::nanoseconds WorldClock::wall_from_world(double world_s) const {
  return std::chrono::nanoseconds(static_cast<long long>(world_s / time_scale_ * 1e9));
}

std::chrono::steady_clock::time_point WorldClock::wall_at(double world_s) const {
  return start_ + wall_from_world(world_s);
}

}  // namespace scancell::simulators
