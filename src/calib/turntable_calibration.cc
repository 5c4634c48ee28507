#include "calib/turntable_calibration.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "calib/circle_fit.h"
#include "calib/prior_cost.h"
#include "calib/sphere_fit.h"

namespace scancell::calib {

namespace {

// |p − (a + Rot(ω, θ + δ)·(s − a))| − r for one raw point p (base frame) seen at commanded angle θ.
struct TurntableSurfaceCost {
  TurntableSurfaceCost(const Vector3& point_base_mm, double angle_rad, double radius_mm)
      : point_(point_base_mm), angle_(angle_rad), radius_(radius_mm) {}

  template <typename T>
  bool operator()(const T* line, const T* sphere_at_zero, const T* angle_offset, T* residual) const {
    // line = [origin a, direction ω] on LineManifold<3>; ω is unit there, normalised again for safety.
    const T norm = ceres::sqrt(line[3] * line[3] + line[4] * line[4] + line[5] * line[5]);
    const T angle = T(angle_) + angle_offset[0];
    const T angle_axis[3] = {line[3] / norm * angle, line[4] / norm * angle, line[5] / norm * angle};
    const T relative[3] = {sphere_at_zero[0] - line[0], sphere_at_zero[1] - line[1], sphere_at_zero[2] - line[2]};
    T rotated[3];
    ceres::AngleAxisRotatePoint(angle_axis, relative, rotated);
    const T dx = T(point_.x()) - (line[0] + rotated[0]);
    const T dy = T(point_.y()) - (line[1] + rotated[1]);
    const T dz = T(point_.z()) - (line[2] + rotated[2]);
    residual[0] = ceres::sqrt(dx * dx + dy * dy + dz * dz) - T(radius_);
    return true;
  }

  static ceres::CostFunction* Create(const Vector3& point_base_mm, double angle_rad, double radius_mm) {
    return new ceres::AutoDiffCostFunction<TurntableSurfaceCost, 1, 6, 3, 1>(
        new TurntableSurfaceCost(point_base_mm, angle_rad, radius_mm));
  }

 private:
  Vector3 point_;
  double angle_;
  double radius_;
};

// The data in base, grouped: per sphere, per commanded angle, the raw points.
struct GroupedScans {
  std::vector<double> angles_rad;  // distinct commanded angles, ascending
  // sphere index → angle index → points in base
  std::map<int, std::map<std::size_t, std::vector<Vector3>>> points;
};

std::size_t angle_index(const std::vector<double>& angles, double angle_rad) {
  const auto it = std::lower_bound(angles.begin(), angles.end(), angle_rad - 1e-9);
  return static_cast<std::size_t>(it - angles.begin());
}

GroupedScans group_scans(const std::vector<TurntableObservation>& observations, const TurntableCalibrationOptions& options) {
  options.Check();
  if (observations.empty()) throw std::invalid_argument("turntable calibration: no observations");
  GroupedScans scans;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const auto& observation = observations[i];
    if (!std::isfinite(observation.table_angle_rad) || observation.sphere < 0 ||
        !observation.base_from_flange.matrix().allFinite() ||
        !geometry::is_proper_rotation(observation.base_from_flange.linear(), 1e-6)) {
      throw std::invalid_argument("turntable calibration: observation " + std::to_string(i) +
                                  " has a bad flange pose, table angle or sphere index");
    }
    check_finite_points(observation.points_scanner_mm, "turntable calibration: observation " + std::to_string(i));
    scans.angles_rad.push_back(observation.table_angle_rad);
  }
  std::sort(scans.angles_rad.begin(), scans.angles_rad.end());
  scans.angles_rad.erase(std::unique(scans.angles_rad.begin(), scans.angles_rad.end(),
                                     [](double a, double b) { return std::abs(a - b) < 1e-9; }),
                         scans.angles_rad.end());
  for (const auto& observation : observations) {
    auto& group = scans.points[observation.sphere][angle_index(scans.angles_rad, observation.table_angle_rad)];
    const Isometry3 base_from_scanner = observation.base_from_flange * options.flange_from_scanner;
    for (const auto& p : observation.points_scanner_mm) group.push_back(base_from_scanner * p);
  }
  return scans;
}

// Orients ω so the sphere centres turn counter-clockwise about it as the commanded angle grows.
Vector3 orient_by_sense_of_rotation(Vector3 axis, const std::vector<std::pair<double, Vector3>>& angle_and_centre,
                                    const Vector3& circle_center) {
  double sense = 0.0;
  for (std::size_t k = 0; k < angle_and_centre.size(); ++k) {
    for (std::size_t l = k + 1; l < angle_and_centre.size(); ++l) {
      const Vector3 a = angle_and_centre[k].second - circle_center;
      const Vector3 b = angle_and_centre[l].second - circle_center;
      const double turned = std::atan2(a.cross(b).dot(axis), a.dot(b));
      sense += std::sin(turned) * std::sin(angle_and_centre[l].first - angle_and_centre[k].first);
    }
  }
  return sense < 0.0 ? Vector3(-axis) : axis;
}

Vector3 rotate_about_axis(const Vector3& point, const Vector3& axis_point, const Vector3& axis, double angle_rad) {
  return geometry::rotation_about_line(axis_point, axis, angle_rad) * point;
}

double rms_of_model(const GroupedScans& scans, const Vector3& axis_point, const Vector3& axis,
                    const std::vector<Vector3>& spheres_at_zero, const std::vector<double>& offsets_rad, double radius,
                    std::size_t* num_points) {
  double sum = 0.0;
  std::size_t count = 0;
  for (const auto& [sphere, by_angle] : scans.points) {
    for (const auto& [k, points] : by_angle) {
      const Vector3 centre =
          rotate_about_axis(spheres_at_zero[static_cast<std::size_t>(sphere)], axis_point, axis,
                            scans.angles_rad[k] + offsets_rad[k]);
      for (const auto& p : points) {
        const double r = (p - centre).norm() - radius;
        sum += r * r;
        ++count;
      }
    }
  }
  *num_points = count;
  return count ? std::sqrt(sum / static_cast<double>(count)) : 0.0;
}

}  // namespace

void TurntableCalibrationOptions::Check() const {
  if (!(std::isfinite(sphere_radius_mm) && sphere_radius_mm > 0.0)) {
    throw std::invalid_argument("turntable calibration: sphere_radius_mm must be a positive number");
  }
  if (!flange_from_scanner.matrix().allFinite() || !geometry::is_proper_rotation(flange_from_scanner.linear(), 1e-6)) {
    throw std::invalid_argument("turntable calibration: flange_from_scanner is not a proper rigid transform");
  }
  if (!(angle_offset_prior_sigma_deg > 0.0)) {
    throw std::invalid_argument("turntable calibration: angle_offset_prior_sigma_deg must be > 0");
  }
  if (!(huber_threshold_sigmas >= 0.0)) throw std::invalid_argument("turntable calibration: huber_threshold_sigmas must be >= 0");
  if (max_iterations < 1) throw std::invalid_argument("turntable calibration: max_iterations must be >= 1");
}

Isometry3 base_from_table_from_axis(const Vector3& point_mm, const Vector3& axis) {
  if (!(axis.norm() > 0.0) || !axis.allFinite() || !point_mm.allFinite()) {
    throw std::invalid_argument("turntable frame: the axis direction is zero or not finite");
  }
  const Vector3 z = axis.normalized();
  Vector3 x = Vector3::UnitX() - Vector3::UnitX().dot(z) * z;
  if (x.norm() < 1e-6) x = Vector3::UnitY() - Vector3::UnitY().dot(z) * z;
  x.normalize();
  geometry::Matrix3 rotation;
  rotation.col(0) = x;
  rotation.col(1) = z.cross(x);
  rotation.col(2) = z;
  return geometry::make_isometry(rotation, point_mm);
}

Isometry3 align_table_frame_to_nominal(const Isometry3& base_from_table, const Isometry3& nominal_base_from_table) {
  const Vector3 z = base_from_table.linear().col(2).normalized();
  const Vector3 axis_point = base_from_table.translation();
  const Vector3 nominal_origin = nominal_base_from_table.translation();
  const Vector3 origin = axis_point + (nominal_origin - axis_point).dot(z) * z;
  const Vector3 nominal_x = nominal_base_from_table.linear().col(0);
  Vector3 x = nominal_x - nominal_x.dot(z) * z;
  if (!(x.norm() > 1e-6)) throw std::invalid_argument("turntable frame: the nominal table x axis lies along the axis");
  x.normalize();
  geometry::Matrix3 rotation;
  rotation.col(0) = x;
  rotation.col(1) = z.cross(x);
  rotation.col(2) = z;
  return geometry::make_isometry(rotation, origin);
}

Isometry3 base_from_table_from_circle_centres(const Vector3& first_center_mm, const Vector3& second_center_mm,
                                              const std::optional<Vector3>& sense_hint) {
  Vector3 axis = second_center_mm - first_center_mm;
  if (!(axis.norm() > 1e-9)) throw std::invalid_argument("turntable frame: the two circle centres coincide");
  if (sense_hint && sense_hint->dot(axis) < 0.0) axis = -axis;
  return base_from_table_from_axis(first_center_mm, axis);
}

TurntableCalibrationReport calibrate_turntable_two_circles(const std::vector<TurntableObservation>& observations,
                                                           const TurntableCalibrationOptions& options) {
  const GroupedScans scans = group_scans(observations, options);
  TurntableCalibrationReport report;
  SphereFitOptions sphere_options;
  sphere_options.known_radius_mm = options.sphere_radius_mm;
  std::vector<std::vector<std::pair<double, Vector3>>> centres_per_sphere;
  std::vector<Circle3d> circles;
  const int num_spheres = scans.points.rbegin()->first + 1;
  for (int sphere = 0; sphere < num_spheres; ++sphere) {
    const auto found = scans.points.find(sphere);
    if (found == scans.points.end() || found->second.size() < 3) {
      throw std::invalid_argument("turntable calibration: sphere " + std::to_string(sphere) +
                                  " needs scans at >= 3 distinct table angles");
    }
    std::vector<std::pair<double, Vector3>> centres;
    std::vector<Vector3> centre_points;
    for (const auto& [k, points] : found->second) {
      const Vector3 centre = fit_sphere(points, sphere_options).center_mm;
      centres.emplace_back(scans.angles_rad[k], centre);
      centre_points.push_back(centre);
    }
    circles.push_back(fit_circle_3d(centre_points));
    centres_per_sphere.push_back(std::move(centres));
  }
  // The paper's axis: from the first circle centre to the second. One sphere only: the circle's normal.
  Vector3 axis = circles.size() >= 2 ? Vector3(circles[1].center_mm - circles[0].center_mm) : circles[0].normal;
  axis = orient_by_sense_of_rotation(axis.normalized(), centres_per_sphere[0], circles[0].center_mm);
  report.base_from_table = base_from_table_from_axis(circles[0].center_mm, axis);
  report.axis_direction_base = report.base_from_table.linear().col(2);
  report.axis_point_base_mm = circles[0].center_mm;
  for (std::size_t j = 0; j < circles.size(); ++j) {
    report.circle_centers_base_mm.push_back(circles[j].center_mm);
    report.circle_radii_mm.push_back(circles[j].radius_mm);
    Vector3 sum = Vector3::Zero();
    for (const auto& [angle, centre] : centres_per_sphere[j]) {
      sum += rotate_about_axis(centre, report.axis_point_base_mm, report.axis_direction_base, -angle);
    }
    report.sphere_centers_at_zero_base_mm.push_back(sum / static_cast<double>(centres_per_sphere[j].size()));
  }
  for (double angle : scans.angles_rad) report.commanded_angles_deg.push_back(geometry::degrees_from_radians(angle));
  report.angle_offsets_deg.assign(scans.angles_rad.size(), 0.0);
  report.rms_residual_mm =
      rms_of_model(scans, report.axis_point_base_mm, report.axis_direction_base, report.sphere_centers_at_zero_base_mm,
                   std::vector<double>(scans.angles_rad.size(), 0.0), options.sphere_radius_mm, &report.num_points);
  return report;
}

TurntableCalibrationReport calibrate_turntable_joint(const std::vector<TurntableObservation>& observations,
                                                     const TurntableCalibrationOptions& options) {
  const TurntableCalibrationReport initial = calibrate_turntable_two_circles(observations, options);
  const GroupedScans scans = group_scans(observations, options);
  double line[6];
  Eigen::Map<Vector3>{line} = initial.axis_point_base_mm;
  Eigen::Map<Vector3>{line + 3} = initial.axis_direction_base;
  std::vector<Vector3> spheres = initial.sphere_centers_at_zero_base_mm;
  std::vector<double> offsets(scans.angles_rad.size(), 0.0);

  auto solve = [&](double huber_threshold_mm) {
    ceres::Problem problem;
    for (const auto& [sphere, by_angle] : scans.points) {
      for (const auto& [k, points] : by_angle) {
        for (const auto& p : points) {
          problem.AddResidualBlock(TurntableSurfaceCost::Create(p, scans.angles_rad[k], options.sphere_radius_mm),
                                   huber_threshold_mm > 0.0 ? new ceres::HuberLoss(huber_threshold_mm) : nullptr, line,
                                   spheres[static_cast<std::size_t>(sphere)].data(), &offsets[k]);
        }
      }
    }
    problem.SetManifold(line, new ceres::LineManifold<3>());
    for (std::size_t k = 0; k < offsets.size(); ++k) {
      if (!problem.HasParameterBlock(&offsets[k])) continue;
      if (k == 0 || !options.estimate_angle_offsets) {
        problem.SetParameterBlockConstant(&offsets[k]);
      } else {
        problem.AddResidualBlock(GaussianPriorCost<1>::Create(Eigen::Matrix<double, 1, 1>(0.0),
                                                              geometry::radians_from_degrees(options.angle_offset_prior_sigma_deg)),
                                 nullptr, &offsets[k]);
      }
    }
    ceres::Solver::Options solver_options;
    solver_options.max_num_iterations = options.max_iterations;
    solver_options.linear_solver_type = ceres::DENSE_QR;
    solver_options.num_threads = 1;
    solver_options.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    if (!summary.IsSolutionUsable()) throw std::runtime_error("turntable calibration: the joint solve failed");
  };
  solve(0.0);
  if (options.huber_threshold_sigmas > 0.0) {
    std::vector<double> residuals;
    const Vector3 axis = Vector3(line[3], line[4], line[5]).normalized();
    for (const auto& [sphere, by_angle] : scans.points) {
      for (const auto& [k, points] : by_angle) {
        const Vector3 centre = rotate_about_axis(spheres[static_cast<std::size_t>(sphere)], Vector3(line[0], line[1], line[2]),
                                                 axis, scans.angles_rad[k] + offsets[k]);
        for (const auto& p : points) residuals.push_back((p - centre).norm() - options.sphere_radius_mm);
      }
    }
    const double sigma = robust_sigma(residuals);
    if (sigma > 0.0) solve(options.huber_threshold_sigmas * sigma);
  }

  TurntableCalibrationReport report;
  const Vector3 axis = Vector3(line[3], line[4], line[5]).normalized();
  const Vector3 point(line[0], line[1], line[2]);
  // The origin where the paper puts it: the centre of sphere 0's circle, the foot of its centre on the axis.
  report.axis_point_base_mm = point + (spheres[0] - point).dot(axis) * axis;
  report.axis_direction_base = axis;
  report.base_from_table = base_from_table_from_axis(report.axis_point_base_mm, axis);
  report.sphere_centers_at_zero_base_mm = spheres;
  report.commanded_angles_deg = initial.commanded_angles_deg;
  for (double offset : offsets) report.angle_offsets_deg.push_back(geometry::degrees_from_radians(offset));
  report.rms_residual_mm = rms_of_model(scans, point, axis, spheres, offsets, options.sphere_radius_mm, &report.num_points);
  return report;
}

}  // namespace scancell::calib
