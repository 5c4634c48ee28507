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
  // The same layout: the observation each point came from (its robot pose), for the clustered 1σ.
  std::map<int, std::map<std::size_t, std::vector<std::size_t>>> observation_of_point;
};

std::size_t angle_index(const std::vector<double>& angles, double angle_rad) {
  const auto it = std::lower_bound(angles.begin(), angles.end(), angle_rad - 1e-9);
  return static_cast<std::size_t>(it - angles.begin());
}

GroupedScans group_scans(const std::vector<TurntableObservation>& observations,
                         const TurntableCalibrationOptions& options) {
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
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const auto& observation = observations[i];
    const std::size_t k = angle_index(scans.angles_rad, observation.table_angle_rad);
    auto& group = scans.points[observation.sphere][k];
    auto& sources = scans.observation_of_point[observation.sphere][k];
    const Isometry3 base_from_scanner = observation.base_from_flange * options.flange_from_scanner;
    for (const auto& p : observation.points_scanner_mm) {
      group.push_back(base_from_scanner * p);
      sources.push_back(i);
    }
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
      const Vector3 centre = rotate_about_axis(spheres_at_zero[static_cast<std::size_t>(sphere)], axis_point, axis,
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
  if (!(huber_threshold_sigmas >= 0.0))
    throw std::invalid_argument("turntable calibration: huber_threshold_sigmas must be >= 0");
  if (max_iterations < 1) throw std::invalid_argument("turntable calibration: max_iterations must be >= 1");
}

namespace {

// The right-handed frame at `origin` with z = `z` (unit) and x the hint made normal to z (unit).
Isometry3 frame_from_z_and_x(const Vector3& z, Vector3 x_hint, const Vector3& origin) {
  x_hint = (x_hint - x_hint.dot(z) * z).normalized();
  geometry::Matrix3 rotation;
  rotation.col(0) = x_hint;
  rotation.col(1) = z.cross(x_hint);
  rotation.col(2) = z;
  return geometry::make_isometry(rotation, origin);
}

}  // namespace

Isometry3 base_from_table_from_axis(const Vector3& point_mm, const Vector3& axis) {
  if (!(axis.norm() > 0.0) || !axis.allFinite() || !point_mm.allFinite()) {
    throw std::invalid_argument("turntable frame: the axis direction is zero or not finite");
  }
  const Vector3 z = axis.normalized();
  const bool along_x = (Vector3::UnitX() - Vector3::UnitX().dot(z) * z).norm() < 1e-6;
  return frame_from_z_and_x(z, along_x ? Vector3::UnitY() : Vector3::UnitX(), point_mm);
}

Isometry3 align_table_frame_to_nominal(const Isometry3& base_from_table, const Isometry3& nominal_base_from_table) {
  const Vector3 z = base_from_table.linear().col(2).normalized();
  const Vector3 axis_point = base_from_table.translation();
  const Vector3 nominal_origin = nominal_base_from_table.translation();
  const Vector3 origin = axis_point + (nominal_origin - axis_point).dot(z) * z;
  const Vector3 nominal_x = nominal_base_from_table.linear().col(0);
  if (!((nominal_x - nominal_x.dot(z) * z).norm() > 1e-6)) {
    throw std::invalid_argument("turntable frame: the nominal table x axis lies along the axis");
  }
  return frame_from_z_and_x(z, nominal_x, origin);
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

namespace {

// The joint method's pose-clustered 1σ (TurntableCalibrationReport). In units of the residuals' own
// scale s (their RMS over the redundancy): H = JᵀJ/s² + the priors' JᵀJ, the meat the per-observation
// sums of the scores Jᵀr/s² (outer products) times G/(G−1) plus the priors' JᵀJ, and Cov = H⁻¹ M H⁻¹ in
// the tangent space of every block, taken to the ambient line [a, ω] by LineManifold's PlusJacobian. The
// Jacobians and residuals come from Problem::Evaluate, which applies the Huber loss as the solver saw it,
// so the sandwich is of the estimator that made the result.
void estimate_axis_uncertainty(ceres::Problem& problem, double* line, std::vector<Vector3>& spheres,
                               std::vector<double>& offsets, const std::vector<ceres::ResidualBlockId>& point_blocks,
                               const std::vector<std::size_t>& point_observations,
                               const std::vector<ceres::ResidualBlockId>& prior_blocks,
                               TurntableCalibrationReport& report) {
  std::vector<double*> blocks = {line};
  for (auto& sphere : spheres) {
    if (problem.HasParameterBlock(sphere.data())) blocks.push_back(sphere.data());
  }
  for (auto& offset : offsets) {
    if (problem.HasParameterBlock(&offset) && !problem.IsParameterBlockConstant(&offset)) blocks.push_back(&offset);
  }
  int parameters = 0;
  for (double* block : blocks) parameters += problem.ParameterBlockTangentSize(block);
  std::map<std::size_t, int> cluster_of;
  for (const std::size_t observation : point_observations)
    cluster_of.emplace(observation, static_cast<int>(cluster_of.size()));
  const int clusters = static_cast<int>(cluster_of.size());
  if (clusters < parameters + 2) {
    report.uncertainty_note = "too few observations (" + std::to_string(clusters) +
                              ") for a pose-clustered 1 sigma of " + std::to_string(parameters) + " parameters";
    return;
  }
  const auto evaluate = [&](const std::vector<ceres::ResidualBlockId>& residual_blocks, std::vector<double>& residuals,
                            Eigen::MatrixXd& jacobian) {
    ceres::Problem::EvaluateOptions options;
    options.residual_blocks = residual_blocks;
    options.parameter_blocks = blocks;
    ceres::CRSMatrix crs;
    problem.Evaluate(options, nullptr, &residuals, nullptr, &crs);
    jacobian = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
    for (int row = 0; row < crs.num_rows; ++row) {
      for (int i = crs.rows[row]; i < crs.rows[row + 1]; ++i) jacobian(row, crs.cols[i]) = crs.values[i];
    }
  };
  std::vector<double> residuals;
  Eigen::MatrixXd jacobian;
  evaluate(point_blocks, residuals, jacobian);
  const Eigen::Map<const Eigen::VectorXd> r(residuals.data(), static_cast<Eigen::Index>(residuals.size()));
  const double redundancy = static_cast<double>(r.size() - parameters);
  if (redundancy <= 0.0) {
    report.uncertainty_note = "no redundancy";
    return;
  }
  const double scale_squared = r.squaredNorm() / redundancy;
  if (!(scale_squared > 0.0)) {
    report.uncertainty_note = "the residuals are all zero";
    return;
  }
  Eigen::MatrixXd bread = jacobian.transpose() * jacobian / scale_squared;
  Eigen::MatrixXd scores = Eigen::MatrixXd::Zero(parameters, clusters);
  for (Eigen::Index i = 0; i < r.size(); ++i) {
    scores.col(cluster_of.at(point_observations[static_cast<std::size_t>(i)])) +=
        jacobian.row(i).transpose() * r(i) / scale_squared;
  }
  Eigen::MatrixXd meat = scores * scores.transpose() * (static_cast<double>(clusters) / (clusters - 1));
  if (!prior_blocks.empty()) {
    std::vector<double> prior_residuals;
    Eigen::MatrixXd prior_jacobian;
    evaluate(prior_blocks, prior_residuals, prior_jacobian);
    bread += prior_jacobian.transpose() * prior_jacobian;
    meat += prior_jacobian.transpose() * prior_jacobian;
  }
  const Eigen::FullPivLU<Eigen::MatrixXd> lu(bread);
  if (!lu.isInvertible()) {
    report.uncertainty_note = "the Jacobian is rank-deficient at the solution";
    return;
  }
  const Eigen::MatrixXd bread_inverse = lu.inverse();
  const Eigen::MatrixXd tangent_covariance = bread_inverse * meat * bread_inverse;

  // To the ambient coordinates of the line and sphere 0 (the axis point is sphere 0's foot on the axis).
  const int line_tangent = problem.ParameterBlockTangentSize(line);
  Eigen::Matrix<double, 6, Eigen::Dynamic, Eigen::RowMajor> plus_jacobian(6, line_tangent);
  ceres::LineManifold<3>().PlusJacobian(line, plus_jacobian.data());
  Eigen::MatrixXd to_ambient = Eigen::MatrixXd::Zero(9, parameters);
  to_ambient.topLeftCorner(6, line_tangent) = plus_jacobian;
  if (blocks.size() > 1 && blocks[1] == spheres[0].data()) to_ambient.block(6, line_tangent, 3, 3).setIdentity();
  const Eigen::MatrixXd ambient = to_ambient * tangent_covariance * to_ambient.transpose();  // [a, ω, s0]

  const Vector3 origin(line[0], line[1], line[2]);
  const Vector3 direction = Vector3(line[3], line[4], line[5]).normalized();
  report.axis_direction_sigma_rad = std::sqrt(std::max(0.0, ambient.block<3, 3>(3, 3).trace()));
  // The axis point p = a + ((s0 − a)·ω) ω, and its error across the axis (the part that moves a merged view).
  const auto axis_point = [](const Eigen::Matrix<double, 9, 1>& x) {
    const Vector3 a = x.head<3>(), w = x.segment<3>(3).normalized(), s0 = x.tail<3>();
    return Vector3(a + (s0 - a).dot(w) * w);
  };
  Eigen::Matrix<double, 9, 1> x;
  x << origin, direction, spheres[0];
  Eigen::Matrix<double, 3, 9> point_jacobian = Eigen::Matrix<double, 3, 9>::Zero();
  for (int i = 0; i < 9; ++i) {
    const double step = 1e-6 * std::max(1.0, std::abs(x(i)));
    Eigen::Matrix<double, 9, 1> plus = x, minus = x;
    plus(i) += step;
    minus(i) -= step;
    point_jacobian.col(i) = (axis_point(plus) - axis_point(minus)) / (2.0 * step);
  }
  const Eigen::Matrix3d across = Eigen::Matrix3d::Identity() - direction * direction.transpose();
  const Eigen::Matrix3d point_covariance = across * point_jacobian * ambient * point_jacobian.transpose() * across;
  report.axis_position_sigma_mm = std::sqrt(std::max(0.0, point_covariance.trace()));
  report.uncertainty_estimated = true;
}

}  // namespace

TurntableCalibrationReport calibrate_turntable_joint(const std::vector<TurntableObservation>& observations,
                                                     const TurntableCalibrationOptions& options) {
  const TurntableCalibrationReport initial = calibrate_turntable_two_circles(observations, options);
  const GroupedScans scans = group_scans(observations, options);
  double line[6];
  Eigen::Map<Vector3>{line} = initial.axis_point_base_mm;
  Eigen::Map<Vector3>{line + 3} = initial.axis_direction_base;
  std::vector<Vector3> spheres = initial.sphere_centers_at_zero_base_mm;
  std::vector<double> offsets(scans.angles_rad.size(), 0.0);

  // The last solve's problem, kept for the covariance: its point residuals and the observation of each.
  std::unique_ptr<ceres::Problem> problem_kept;
  std::vector<ceres::ResidualBlockId> point_blocks;
  std::vector<std::size_t> point_observations;
  std::vector<ceres::ResidualBlockId> prior_blocks;
  auto solve = [&](double huber_threshold_mm) {
    problem_kept = std::make_unique<ceres::Problem>();
    ceres::Problem& problem = *problem_kept;
    point_blocks.clear();
    point_observations.clear();
    prior_blocks.clear();
    for (const auto& [sphere, by_angle] : scans.points) {
      for (const auto& [k, points] : by_angle) {
        const auto& sources = scans.observation_of_point.at(sphere).at(k);
        for (std::size_t i = 0; i < points.size(); ++i) {
          point_blocks.push_back(problem.AddResidualBlock(
              TurntableSurfaceCost::Create(points[i], scans.angles_rad[k], options.sphere_radius_mm),
              huber_threshold_mm > 0.0 ? new ceres::HuberLoss(huber_threshold_mm) : nullptr, line,
              spheres[static_cast<std::size_t>(sphere)].data(), &offsets[k]));
          point_observations.push_back(sources[i]);
        }
      }
    }
    problem.SetManifold(line, new ceres::LineManifold<3>());
    for (std::size_t k = 0; k < offsets.size(); ++k) {
      if (!problem.HasParameterBlock(&offsets[k])) continue;
      if (k == 0 || !options.estimate_angle_offsets) {
        problem.SetParameterBlockConstant(&offsets[k]);
      } else {
        prior_blocks.push_back(problem.AddResidualBlock(
            GaussianPriorCost<1>::Create(Eigen::Matrix<double, 1, 1>(0.0),
                                         geometry::radians_from_degrees(options.angle_offset_prior_sigma_deg)),
            nullptr, &offsets[k]));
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
        const Vector3 centre =
            rotate_about_axis(spheres[static_cast<std::size_t>(sphere)], Vector3(line[0], line[1], line[2]), axis,
                              scans.angles_rad[k] + offsets[k]);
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
  report.rms_residual_mm =
      rms_of_model(scans, point, axis, spheres, offsets, options.sphere_radius_mm, &report.num_points);
  estimate_axis_uncertainty(*problem_kept, line, spheres, offsets, point_blocks, point_observations, prior_blocks,
                            report);
  return report;
}

}  // namespace scancell::calib
