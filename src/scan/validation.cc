#include "scan/validation.h"

#include <stdexcept>

namespace scancell::scan {

MergedSphereValidation validate_merged_sphere(const std::vector<Vector3>& merged_points_mm,
                                              std::optional<double> certified_radius_mm) {
  MergedSphereValidation validation;
  validation.fit = calib::fit_sphere(merged_points_mm);
  validation.d_system_mm = validation.fit.rms_residual_mm;
  if (certified_radius_mm) validation.radius_error_mm = validation.fit.radius_mm - *certified_radius_mm;
  return validation;
}

BallBarValidation validate_ball_bar(const std::vector<Vector3>& points_mm, const Vector3& nominal_first_center_mm,
                                    const Vector3& nominal_second_center_mm, double ball_radius_mm,
                                    double certified_length_mm) {
  if (!(ball_radius_mm > 0.0 && certified_length_mm > 0.0)) {
    throw std::invalid_argument("ball bar: radius and certified length must be > 0");
  }
  std::vector<Vector3> first, second;
  for (const auto& p : points_mm) {
    const double to_first = (p - nominal_first_center_mm).norm();
    const double to_second = (p - nominal_second_center_mm).norm();
    if (std::min(to_first, to_second) > 1.5 * ball_radius_mm) continue;
    (to_first <= to_second ? first : second).push_back(p);
  }
  calib::SphereFitOptions options;
  options.known_radius_mm = ball_radius_mm;
  BallBarValidation validation;
  validation.first = calib::fit_sphere(first, options);
  validation.second = calib::fit_sphere(second, options);
  validation.measured_length_mm = (validation.first.center_mm - validation.second.center_mm).norm();
  validation.length_error_mm = validation.measured_length_mm - certified_length_mm;
  return validation;
}

}  // namespace scancell::scan
