#pragma once
// A one-dimensional point-to-point move with a trapezoidal speed profile (constant acceleration, cruise,
// constant deceleration), which can be stopped early with the deceleration ramp. The robot's linear and
// joint moves and the stepper axes all move this way.

namespace scancell::simulators {

class TrapezoidProfile {
 public:
  TrapezoidProfile() = default;
  // Throws std::invalid_argument unless distance >= 0 and speed, acceleration and deceleration > 0.
  TrapezoidProfile(double distance, double speed, double acceleration, double deceleration);

  // A move already at `speed` that only decelerates to rest (a quick stop of a running drive).
  static TrapezoidProfile deceleration_from(double speed, double deceleration);

  // Time from start to rest (after stop_at(), to the stopped rest).
  double duration_s() const;
  // Distance covered at time t after the start, clamped to [0, end distance].
  double position_at(double t) const;
  double speed_at(double t) const;
  // From time t on, decelerate to rest. Stopping after the end changes nothing.
  void stop_at(double t);
  bool stopped() const { return stopped_; }
  // Where the move comes to rest: the full distance, or less after stop_at().
  double end_position() const;
  double distance() const { return distance_; }

 private:
  double nominal_position_at(double t) const;
  double nominal_speed_at(double t) const;

  double distance_ = 0.0;
  double acceleration_ = 1.0;
  double deceleration_ = 1.0;
  double peak_speed_ = 0.0;
  double accel_end_s_ = 0.0;
  double cruise_end_s_ = 0.0;
  double nominal_end_s_ = 0.0;
  bool stopped_ = false;
  double stop_s_ = 0.0;
  double stop_position_ = 0.0;
  double stop_speed_ = 0.0;
};

}  // namespace scancell::simulators
