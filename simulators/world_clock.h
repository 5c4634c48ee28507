#pragma once
// The one clock of the simulated cell. Robot, turntable, stage and camera all read their time from it, so a
// frame shows the robot and the table where they were at that moment. World time may run faster than the
// wall clock (`time_scale` world seconds per wall second) so that a full calibration fits in a test's
// minutes; 1.0 for the demo. A manual clock, advanced only by `advance()`, serves in-process unit tests.

#include <atomic>
#include <chrono>

namespace scancell::simulators {

class WorldClock {
 public:
  // A clock that runs with the wall clock (steady), scaled. Throws std::invalid_argument unless
  // 0 < time_scale <= 1000.
  explicit WorldClock(double time_scale = 1.0);
  // A clock that stands still until advance() is called.
  static WorldClock manual();

  WorldClock(const WorldClock&) = delete;
  WorldClock& operator=(const WorldClock&) = delete;
  WorldClock(WorldClock&& other) noexcept;

  // World seconds since the clock was created.
  double now_s() const;
  double time_scale() const { return time_scale_; }
  bool is_manual() const { return manual_; }
  // Manual clocks only (std::logic_error otherwise): moves the time forward by world_s >= 0.
  void advance(double world_s);

  // The wall duration that a world duration takes.
  std::chrono::nanoseconds wall_from_world(double world_s) const;
  // The steady-clock instant at which world time `world_s` is reached (real clocks only).
  std::chrono::steady_clock::time_point wall_at(double world_s) const;

 private:
  WorldClock(double time_scale, bool manual);
  double time_scale_ = 1.0;
  bool manual_ = false;
  std::chrono::steady_clock::time_point start_;
  std::atomic<double> manual_time_s_{0.0};
};

}  // namespace scancell::simulators
