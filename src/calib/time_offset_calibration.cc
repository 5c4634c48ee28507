#include "calib/time_offset_calibration.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include <Eigen/LU>

#include "calib/sphere_fit.h"

namespace scancell::calib {

SphereCentreEstimate fit_pass_sphere(const TimeOffsetPass& pass, double sphere_radius_mm, std::size_t min_points) {
  std::vector<Vector3> points;
  std::vector<std::size_t> profile_of_point;
  std::size_t profiles = 0;
  for (std::size_t k = 0; k < pass.profiles_base_mm.size(); ++k) {
    if (pass.profiles_base_mm[k].empty()) continue;
    ++profiles;
    for (const Vector3& p : pass.profiles_base_mm[k]) {
      points.push_back(p);
      profile_of_point.push_back(k);
    }
  }
  if (points.size() < min_points) {
    throw std::invalid_argument("the pass saw " + std::to_string(points.size()) + " points of the sphere (at least " +
                                std::to_string(min_points) + " are needed)");
  }
  if (profiles < 3) throw std::invalid_argument("the pass saw the sphere in " + std::to_string(profiles) + " profiles");
  SphereFitOptions options;
  options.known_radius_mm = sphere_radius_mm;
  const SphereFitReport fit = fit_sphere(points, options);

  // The sandwich of the fit that was made: plain least squares, then Huber at 3 robust sigmas (fit_sphere's
  // default). ψ(r) = r inside the threshold and ±k outside; ψ' = 1 inside, 0 outside. The residual's
  // gradient with respect to the centre is −n, n the unit vector from the centre to the point.
  std::vector<double> residuals(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) residuals[i] = (points[i] - fit.center_mm).norm() - sphere_radius_mm;
  const double threshold = options.huber_threshold_sigmas * robust_sigma(residuals);
  Eigen::Matrix3d bread = Eigen::Matrix3d::Zero();
  std::vector<Vector3> scores(pass.profiles_base_mm.size(), Vector3::Zero());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vector3 n = (points[i] - fit.center_mm).normalized();
    const double r = residuals[i];
    const bool inside = !(threshold > 0.0) || std::abs(r) <= threshold;
    if (inside) bread += n * n.transpose();
    scores[profile_of_point[i]] += n * (inside ? r : std::copysign(threshold, r));
  }
  Eigen::Matrix3d meat = Eigen::Matrix3d::Zero();
  for (const Vector3& g : scores) meat += g * g.transpose();
  meat *= static_cast<double>(profiles) / static_cast<double>(profiles - 1);
  const Eigen::FullPivLU<Eigen::Matrix3d> lu(bread);
  if (!lu.isInvertible()) throw std::invalid_argument("the pass's sphere points do not determine its centre");
  const Eigen::Matrix3d bread_inverse = lu.inverse();

  SphereCentreEstimate estimate;
  estimate.center_mm = fit.center_mm;
  estimate.covariance_mm2 = bread_inverse * meat * bread_inverse;
  estimate.points = points.size();
  estimate.profiles = profiles;
  return estimate;
}

TimeOffsetPairEstimate estimate_time_offset_pair(const TimeOffsetPass& forward, const TimeOffsetPass& backward,
                                                 const Vector3& direction, double sphere_radius_mm) {
  if (!(std::abs(direction.norm() - 1.0) < 1e-6))
    throw std::invalid_argument("the pass direction must be a unit vector");
  const double speed_sum = forward.speed_mm_s + backward.speed_mm_s;
  if (!(speed_sum > 0.0)) throw std::invalid_argument("the passes' speeds must be positive");
  TimeOffsetPairEstimate pair;
  try {
    pair.forward = fit_pass_sphere(forward, sphere_radius_mm);
  } catch (const std::invalid_argument& error) {
    throw std::invalid_argument(std::string("forward pass: ") + error.what());
  }
  try {
    pair.backward = fit_pass_sphere(backward, sphere_radius_mm);
  } catch (const std::invalid_argument& error) {
    throw std::invalid_argument(std::string("backward pass: ") + error.what());
  }
  const Vector3 difference = pair.forward.center_mm - pair.backward.center_mm;
  pair.offset_s = difference.dot(direction) / speed_sum;
  const double variance_mm2 = direction.dot((pair.forward.covariance_mm2 + pair.backward.covariance_mm2) * direction);
  pair.sigma_s = std::sqrt(std::max(0.0, variance_mm2)) / speed_sum;
  pair.across_the_pass_mm = (difference - difference.dot(direction) * direction).norm();
  return pair;
}

TimeOffsetEstimate combine_time_offset_pairs(const std::vector<TimeOffsetPairEstimate>& pairs) {
  if (pairs.empty()) throw std::invalid_argument("no pass pairs");
  TimeOffsetEstimate estimate;
  double variance = 0.0;
  for (const auto& pair : pairs) {
    estimate.offset_s += pair.offset_s;
    variance += pair.sigma_s * pair.sigma_s;
  }
  const double n = static_cast<double>(pairs.size());
  estimate.offset_s /= n;
  estimate.sigma_s = std::sqrt(variance) / n;
  for (const auto& pair : pairs)
    estimate.spread_s = std::max(estimate.spread_s, std::abs(pair.offset_s - estimate.offset_s));
  return estimate;
}

}  // namespace scancell::calib
