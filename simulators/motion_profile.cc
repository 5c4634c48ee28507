#include "simulators/motion_profile.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace scancell::simulators {

TrapezoidProfile::TrapezoidProfile(double distance, double speed, double acceleration, double deceleration)
    : distance_(distance), acceleration_(acceleration), deceleration_(deceleration) {
  if (!(distance >= 0.0) || !(speed > 0.0) || !(acceleration > 0.0) || !(deceleration > 0.0) ||
      !std::isfinite(distance) || !std::isfinite(speed)) {
    throw std::invalid_argument("trapezoid profile: needs distance >= 0 and positive speed and ramps");
  }
  // Triangle when the ramps alone cover the distance: v² / 2a + v² / 2d = D.
  const double triangle_peak = std::sqrt(2.0 * distance * acceleration * deceleration / (acceleration + deceleration));
  peak_speed_ = std::min(speed, triangle_peak);
  accel_end_s_ = peak_speed_ / acceleration;
  const double ramp_distance =
      peak_speed_ * peak_speed_ / (2.0 * acceleration) + peak_speed_ * peak_speed_ / (2.0 * deceleration);
  const double cruise_s = peak_speed_ > 0.0 ? std::max(0.0, distance - ramp_distance) / peak_speed_ : 0.0;
  cruise_end_s_ = accel_end_s_ + cruise_s;
  nominal_end_s_ = cruise_end_s_ + peak_speed_ / deceleration;
}

TrapezoidProfile TrapezoidProfile::deceleration_from(double speed, double deceleration) {
  if (!(speed >= 0.0) || !(deceleration > 0.0)) {
    throw std::invalid_argument("trapezoid profile: deceleration_from needs speed >= 0 and deceleration > 0");
  }
  TrapezoidProfile profile;
  profile.deceleration_ = deceleration;
  profile.peak_speed_ = speed;
  profile.distance_ = speed * speed / (2.0 * deceleration);
  profile.accel_end_s_ = 0.0;
  profile.cruise_end_s_ = 0.0;
  profile.nominal_end_s_ = speed / deceleration;
  return profile;
}

double TrapezoidProfile::nominal_position_at(double t) const {
  if (t <= 0.0) return 0.0;
  if (t >= nominal_end_s_) return distance_;
  if (t < accel_end_s_) return 0.5 * acceleration_ * t * t;
  const double at_accel_end = 0.5 * acceleration_ * accel_end_s_ * accel_end_s_;
  if (t < cruise_end_s_) return at_accel_end + peak_speed_ * (t - accel_end_s_);
  const double remaining = nominal_end_s_ - t;
  return std::clamp(distance_ - 0.5 * deceleration_ * remaining * remaining, 0.0, distance_);
}

double TrapezoidProfile::nominal_speed_at(double t) const {
  if (t <= 0.0 || t >= nominal_end_s_) return 0.0;
  if (t < accel_end_s_) return acceleration_ * t;
  if (t < cruise_end_s_) return peak_speed_;
  return deceleration_ * (nominal_end_s_ - t);
}

double TrapezoidProfile::duration_s() const {
  if (!stopped_) return nominal_end_s_;
  return stop_s_ + stop_speed_ / deceleration_;
}

double TrapezoidProfile::end_position() const {
  if (!stopped_) return distance_;
  return std::min(distance_, stop_position_ + stop_speed_ * stop_speed_ / (2.0 * deceleration_));
}

double TrapezoidProfile::position_at(double t) const {
  if (!stopped_ || t <= stop_s_) return nominal_position_at(t);
  const double tau = std::min(t - stop_s_, stop_speed_ / deceleration_);
  return std::min(end_position(), stop_position_ + stop_speed_ * tau - 0.5 * deceleration_ * tau * tau);
}

double TrapezoidProfile::speed_at(double t) const {
  if (!stopped_ || t <= stop_s_) return nominal_speed_at(t);
  return std::max(0.0, stop_speed_ - deceleration_ * (t - stop_s_));
}

void TrapezoidProfile::stop_at(double t) {
  if (stopped_ || t >= duration_s()) return;
  t = std::max(t, 0.0);
  stop_position_ = nominal_position_at(t);
  stop_speed_ = nominal_speed_at(t);
  stop_s_ = t;
  stopped_ = true;
}

}  // namespace scancell::simulators
