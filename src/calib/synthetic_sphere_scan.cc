#include "calib/synthetic_sphere_scan.h"

#include <cmath>
#include <stdexcept>

#include "calib/sphere_pose_planner.h"

namespace scancell::calib {

void SyntheticScannerModel::Check() const {
  if (std::abs(laser_plane_normal.norm() - 1.0) > 1e-9 || std::abs(width_direction.norm() - 1.0) > 1e-9 ||
      std::abs(laser_plane_normal.dot(width_direction)) > 1e-9) {
    throw std::invalid_argument("scanner model: normal and width direction must be orthonormal");
  }
  if (std::abs(laser_plane_normal.dot(field_center_mm - laser_plane_point_mm)) > 1e-9) {
    throw std::invalid_argument("scanner model: the field centre must lie in the laser plane");
  }
  if (!(half_width_mm > 0.0 && half_depth_mm > 0.0) || points_per_profile < 3) {
    throw std::invalid_argument("scanner model: bad field size or point count");
  }
}

SyntheticScannerModel SyntheticScannerModel::paper_like() {
  SyntheticScannerModel model;
  const Vector3 abc(0.9398, 0.0044, 0.3416);
  const double d = 4.1925;
  model.laser_plane_normal = abc.normalized();
  model.laser_plane_point_mm = -d / abc.squaredNorm() * abc;
  // The camera centre of the paper's extrinsics (R_w ≈ −I, T_w = (10.36, 9.20, 131.96)).
  model.camera_center_mm = Vector3(10.3642, 9.2040, 131.957);
  // Field centre: the plane point at Y = 9.2, Z = 0 (the middle of the depth of field, under the camera).
  const double y = 9.2040;
  model.field_center_mm = Vector3(-(abc.y() * y + d) / abc.x(), y, 0.0);
  const Vector3 y_axis = Vector3::UnitY();
  model.width_direction = (y_axis - y_axis.dot(model.laser_plane_normal) * model.laser_plane_normal).normalized();
  if (model.depth_direction().dot(model.camera_center_mm - model.field_center_mm) < 0.0) {
    model.width_direction = -model.width_direction;
  }
  // The laser sits beside the camera, in the plane, ~140 mm up the depth direction.
  model.laser_source_mm = model.field_center_mm + 140.0 * model.depth_direction();
  model.half_width_mm = 20.0;
  model.half_depth_mm = 12.0;
  return model;
}

std::vector<Vector3> sphere_profile(const SyntheticScannerModel& scanner, const Vector3& sphere_center_scanner_mm,
                                    double sphere_radius_mm) {
  const Vector3& n = scanner.laser_plane_normal;
  const double height = n.dot(sphere_center_scanner_mm - scanner.laser_plane_point_mm);
  if (std::abs(height) >= sphere_radius_mm) return {};
  const Vector3 circle_center = sphere_center_scanner_mm - height * n;
  const double rho = std::sqrt(sphere_radius_mm * sphere_radius_mm - height * height);
  const Vector3 u = scanner.width_direction;
  const Vector3 v = scanner.depth_direction();
  // Sample the circle finely, keep the visible samples, then take points_per_profile of them evenly.
  constexpr int kSamples = 4000;
  std::vector<Vector3> visible;
  for (int k = 0; k < kSamples; ++k) {
    const double angle = 2.0 * geometry::kPi * (k + 0.5) / kSamples;
    const Vector3 p = circle_center + rho * (std::cos(angle) * u + std::sin(angle) * v);
    const Vector3 surface_normal = (p - sphere_center_scanner_mm) / sphere_radius_mm;
    if (surface_normal.dot(scanner.camera_center_mm - p) <= 0.0) continue;
    if (surface_normal.dot(scanner.laser_source_mm - p) <= 0.0) continue;
    const Vector3 in_field = p - scanner.field_center_mm;
    if (std::abs(in_field.dot(u)) > scanner.half_width_mm || std::abs(in_field.dot(v)) > scanner.half_depth_mm)
      continue;
    visible.push_back(p);
  }
  // The full visible arc is at most half the circle (kSamples / 2 samples): scale the count to the arc.
  const std::size_t wanted =
      std::max<std::size_t>(3, scanner.points_per_profile * visible.size() / static_cast<std::size_t>(kSamples / 2));
  if (visible.size() < 3) return {};
  std::vector<Vector3> points;
  const std::size_t count = std::min(wanted, visible.size());
  for (std::size_t k = 0; k < count; ++k) points.push_back(visible[k * visible.size() / count]);
  return points;
}

Isometry3 perturb_pose(const Isometry3& base_from_flange, const SphereScanNoise& noise, std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  const Vector3 shift(gauss(rng), gauss(rng), gauss(rng));
  const Vector3 turn(gauss(rng), gauss(rng), gauss(rng));
  Isometry3 actual = base_from_flange;
  actual.translation() += noise.robot_translation_sigma_mm * shift;
  const Vector3 rotation_vector = noise.robot_rotation_sigma_rad * turn;
  if (rotation_vector.norm() > 0.0) {
    actual.linear() = Eigen::AngleAxisd(rotation_vector.norm(), rotation_vector.normalized()).toRotationMatrix() *
                      base_from_flange.linear();
  }
  return actual;
}

void add_sensor_noise(const SyntheticScannerModel& scanner, double sigma_mm, std::vector<Vector3>* points,
                      std::mt19937_64& rng) {
  if (sigma_mm <= 0.0) return;
  std::normal_distribution<double> gauss(0.0, sigma_mm);
  const Vector3 u = scanner.width_direction;
  const Vector3 v = scanner.depth_direction();
  for (auto& p : *points) p += gauss(rng) * u + gauss(rng) * v;
}

std::vector<SyntheticObservation> simulate_sphere_scan(const SyntheticScannerModel& scanner,
                                                       const Isometry3& flange_from_scanner,
                                                       const Vector3& sphere_center_base_mm, double sphere_radius_mm,
                                                       const std::vector<Isometry3>& reported_base_from_flange,
                                                       const SphereScanNoise& noise, std::size_t profiles_per_pose,
                                                       std::mt19937_64& rng) {
  scanner.Check();
  std::vector<SyntheticObservation> observations;
  for (const auto& reported : reported_base_from_flange) {
    SyntheticObservation observation;
    observation.reported_base_from_flange = reported;
    observation.true_base_from_flange = perturb_pose(reported, noise, rng);
    const Vector3 center_scanner =
        (observation.true_base_from_flange * flange_from_scanner).inverse() * sphere_center_base_mm;
    const std::vector<Vector3> profile = sphere_profile(scanner, center_scanner, sphere_radius_mm);
    for (std::size_t k = 0; k < profiles_per_pose; ++k) {
      std::vector<Vector3> noisy = profile;
      add_sensor_noise(scanner, noise.sensor_sigma_mm, &noisy, rng);
      observation.points_scanner_mm.insert(observation.points_scanner_mm.end(), noisy.begin(), noisy.end());
    }
    observations.push_back(std::move(observation));
  }
  return observations;
}

std::vector<TcpObservation> tcp_observations(const std::vector<SyntheticObservation>& observations) {
  std::vector<TcpObservation> result;
  result.reserve(observations.size());
  for (const auto& observation : observations) {
    result.push_back({observation.reported_base_from_flange, observation.points_scanner_mm});
  }
  return result;
}

std::vector<TurntableObservation> simulate_turntable_scan(const SyntheticScannerModel& scanner,
                                                          const Isometry3& flange_from_scanner,
                                                          const SyntheticTurntableScene& scene,
                                                          std::size_t profiles_per_sphere, const SphereScanNoise& noise,
                                                          std::mt19937_64& rng) {
  if (!scene.angle_errors_rad.empty() && scene.angle_errors_rad.size() != scene.commanded_angles_rad.size()) {
    throw std::invalid_argument("turntable scene: one angle error per commanded angle, or none");
  }
  std::vector<TurntableObservation> observations;
  for (std::size_t k = 0; k < scene.commanded_angles_rad.size(); ++k) {
    const double actual =
        scene.commanded_angles_rad[k] + (scene.angle_errors_rad.empty() ? 0.0 : scene.angle_errors_rad[k]);
    for (std::size_t j = 0; j < scene.sphere_centers_table_mm.size(); ++j) {
      const Vector3 centre_base =
          geometry::base_from_turned_table(scene.base_from_table, actual) * scene.sphere_centers_table_mm[j];
      const auto poses =
          plan_sphere_sweep(centre_base, scene.sphere_radius_mm, flange_from_scanner, scanner, profiles_per_sphere);
      for (auto& observation : simulate_sphere_scan(scanner, flange_from_scanner, centre_base, scene.sphere_radius_mm,
                                                    poses, noise, 1, rng)) {
        observations.push_back({observation.reported_base_from_flange, std::move(observation.points_scanner_mm),
                                scene.commanded_angles_rad[k], static_cast<int>(j)});
      }
    }
  }
  return observations;
}

Isometry3 paper_flange_from_scanner() {
  geometry::Matrix3 printed;
  printed << -0.0070, -0.9998, 0.0030,  //
      0.1476, -0.0040, -0.9890,         //
      0.9890, -0.0064, 0.1477;
  // det(printed) ≈ +1: a proper rotation up to print rounding (nearest_rotation refuses a reflection).
  return geometry::make_isometry(geometry::nearest_rotation(printed), Vector3(527.215, 11.762, 420.643));
}

}  // namespace scancell::calib
