#include "calib/sphere_pose_planner.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace scancell::calib {

namespace {

double fractional(double x) { return x - std::floor(x); }

// Where the sphere centre sits in the scanner frame for a laser-plane offset: the visible arc (centre depth to
// centre depth + ρ) is put in the middle of the field's depth, then moved by the jitters.
Vector3 sphere_center_in_scanner(const SyntheticScannerModel& scanner, double radius, double offset_mm, double width_mm,
                                 double depth_jitter_mm) {
  const double rho = std::sqrt(std::max(0.0, radius * radius - offset_mm * offset_mm));
  const double depth = std::clamp(-0.5 * rho + depth_jitter_mm, -scanner.half_depth_mm, scanner.half_depth_mm);
  return scanner.field_center_mm + offset_mm * scanner.laser_plane_normal + width_mm * scanner.width_direction +
         depth * scanner.depth_direction();
}

Isometry3 flange_pose_for(const geometry::Matrix3& base_from_scanner_rotation, const Vector3& sphere_center_base_mm,
                          const Vector3& sphere_center_scanner_mm, const Isometry3& flange_from_scanner) {
  const Isometry3 base_from_scanner = geometry::make_isometry(
      base_from_scanner_rotation, sphere_center_base_mm - base_from_scanner_rotation * sphere_center_scanner_mm);
  return base_from_scanner * flange_from_scanner.inverse();
}

}  // namespace

void TcpPosePlanOptions::Check() const {
  if (num_poses < 3) throw std::invalid_argument("pose plan: num_poses must be >= 3");
  if (!(max_yaw_deg >= 0.0 && max_yaw_deg <= 180.0)) throw std::invalid_argument("pose plan: max_yaw_deg in [0, 180]");
  if (!(min_tilt_deg >= 0.0 && max_tilt_deg >= min_tilt_deg && max_tilt_deg < 90.0)) {
    throw std::invalid_argument("pose plan: need 0 <= min_tilt_deg <= max_tilt_deg < 90");
  }
  if (!(min_offset_fraction >= 0.0 && max_offset_fraction >= min_offset_fraction && max_offset_fraction < 1.0)) {
    throw std::invalid_argument("pose plan: need 0 <= min_offset_fraction <= max_offset_fraction < 1");
  }
  if (!(width_spread_mm >= 0.0 && depth_spread_mm >= 0.0))
    throw std::invalid_argument("pose plan: spreads must be >= 0");
  if (!geometry::is_proper_rotation(base_from_scanner_nominal_rotation, 1e-6)) {
    throw std::invalid_argument("pose plan: base_from_scanner_nominal_rotation is not a proper rotation");
  }
}

TcpPosePlan plan_tcp_poses(const Vector3& nominal_sphere_center_base_mm, double sphere_radius_mm,
                           const Isometry3& nominal_flange_from_scanner, const SyntheticScannerModel& scanner,
                           const TcpPosePlanOptions& options, const ObservabilityOptions& observability) {
  options.Check();
  scanner.Check();
  if (!(sphere_radius_mm > 0.0)) throw std::invalid_argument("pose plan: sphere_radius_mm must be > 0");
  TcpPosePlan plan;
  std::vector<TcpObservation> simulated;
  plan.fewest_points_in_a_profile = std::numeric_limits<std::size_t>::max();
  // Low-discrepancy (golden-ratio) sequences spread yaw, tilt, tilt azimuth, offset and the jitters evenly
  // and independently over the poses.
  constexpr double kGolden[] = {0.6180339887498949, 0.7548776662466927, 0.5698402909980532,
                                0.4301597090019468, 0.3247179572447460, 0.8191725133961645};
  for (std::size_t k = 0; k < options.num_poses; ++k) {
    const double index = static_cast<double>(k) + 0.5;
    const double yaw =
        geometry::radians_from_degrees(options.max_yaw_deg * (2.0 * fractional(index * kGolden[0]) - 1.0));
    const double tilt = geometry::radians_from_degrees(
        options.min_tilt_deg + (options.max_tilt_deg - options.min_tilt_deg) * fractional(index * kGolden[1]));
    const double azimuth = 2.0 * geometry::kPi * fractional(index * kGolden[2]);
    const double side = (k % 2 == 0) ? 1.0 : -1.0;
    const double offset = side * sphere_radius_mm *
                          (options.min_offset_fraction + (options.max_offset_fraction - options.min_offset_fraction) *
                                                             fractional(index * kGolden[3]));
    const double width = options.width_spread_mm * (2.0 * fractional(index * kGolden[4]) - 1.0);
    const double depth = options.depth_spread_mm * (2.0 * fractional(index * kGolden[5]) - 1.0);
    const geometry::Matrix3 rotation =
        Eigen::AngleAxisd(yaw, Vector3::UnitZ()).toRotationMatrix() *
        Eigen::AngleAxisd(tilt, Vector3(std::cos(azimuth), std::sin(azimuth), 0.0)).toRotationMatrix() *
        options.base_from_scanner_nominal_rotation;
    // On the camera's side of the laser plane the lit circle turns away from the camera as the offset grows
    // (a ~20° triangulation angle sees little beyond ~0.8 r): shrink the offset until enough is seen.
    double shrunk_offset = offset;
    Vector3 center_scanner = sphere_center_in_scanner(scanner, sphere_radius_mm, shrunk_offset, width, depth);
    while (sphere_profile(scanner, center_scanner, sphere_radius_mm).size() < options.min_points_per_profile &&
           std::abs(shrunk_offset) * 0.95 >= options.min_offset_fraction * sphere_radius_mm) {
      shrunk_offset *= 0.95;
      center_scanner = sphere_center_in_scanner(scanner, sphere_radius_mm, shrunk_offset, width, depth);
    }
    const Isometry3 base_from_flange =
        flange_pose_for(rotation, nominal_sphere_center_base_mm, center_scanner, nominal_flange_from_scanner);
    plan.base_from_flange.push_back(base_from_flange);
    TcpObservation observation{base_from_flange, sphere_profile(scanner, center_scanner, sphere_radius_mm)};
    plan.fewest_points_in_a_profile = std::min(plan.fewest_points_in_a_profile, observation.points_scanner_mm.size());
    simulated.push_back(std::move(observation));
  }
  plan.observability = assess_tcp_observability(simulated, nominal_flange_from_scanner, nominal_sphere_center_base_mm,
                                                sphere_radius_mm, observability);
  if (plan.fewest_points_in_a_profile < options.min_points_per_profile) {
    plan.message = "a pose sees only " + std::to_string(plan.fewest_points_in_a_profile) +
                   " points of the sphere (need " + std::to_string(options.min_points_per_profile) + ")";
  } else if (!plan.observability.ok()) {
    plan.message = std::string("not observable: ") + plan.observability.message;
  } else {
    plan.ok = true;
  }
  return plan;
}

std::vector<Isometry3> plan_sphere_sweep(const Vector3& sphere_center_base_mm, double sphere_radius_mm,
                                         const Isometry3& flange_from_scanner, const SyntheticScannerModel& scanner,
                                         std::size_t num_profiles, const geometry::Matrix3& base_from_scanner_rotation,
                                         double max_offset_fraction) {
  scanner.Check();
  if (num_profiles < 2) throw std::invalid_argument("sphere sweep: num_profiles must be >= 2");
  if (!(max_offset_fraction > 0.0 && max_offset_fraction < 1.0)) {
    throw std::invalid_argument("sphere sweep: max_offset_fraction must be in (0, 1)");
  }
  std::vector<Isometry3> poses;
  for (std::size_t k = 0; k < num_profiles; ++k) {
    const double offset = sphere_radius_mm * max_offset_fraction *
                          (2.0 * static_cast<double>(k) / static_cast<double>(num_profiles - 1) - 1.0);
    // A fixed depth (half a radius below the field centre) keeps the path a straight line.
    const Vector3 center_scanner = scanner.field_center_mm + offset * scanner.laser_plane_normal -
                                   0.5 * sphere_radius_mm * scanner.depth_direction();
    poses.push_back(
        flange_pose_for(base_from_scanner_rotation, sphere_center_base_mm, center_scanner, flange_from_scanner));
  }
  return poses;
}

}  // namespace scancell::calib
