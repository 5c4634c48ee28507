#include "calib/sphere_fit.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace scancell::calib {

namespace {

// Geometric sphere residual |p − c| − r (mm).
struct SphereDistanceCost {
  explicit SphereDistanceCost(const Vector3& point_mm) : point_mm_(point_mm) {}

  template <typename T>
  bool operator()(const T* center, const T* radius, T* residual) const {
    const T dx = T(point_mm_.x()) - center[0];
    const T dy = T(point_mm_.y()) - center[1];
    const T dz = T(point_mm_.z()) - center[2];
    residual[0] = ceres::sqrt(dx * dx + dy * dy + dz * dz) - radius[0];
    return true;
  }

  static ceres::CostFunction* Create(const Vector3& point_mm) {
    return new ceres::AutoDiffCostFunction<SphereDistanceCost, 1, 3, 1>(new SphereDistanceCost(point_mm));
  }

 private:
  Vector3 point_mm_;
};

double rms_of_residuals(const std::vector<Vector3>& points_mm, const Vector3& center, double radius,
                        double inlier_threshold, std::size_t* inliers) {
  double sum = 0.0;
  std::size_t count = 0;
  for (const auto& p : points_mm) {
    const double r = (p - center).norm() - radius;
    sum += r * r;
    if (std::abs(r) <= inlier_threshold) ++count;
  }
  if (inliers) *inliers = count;
  return points_mm.empty() ? 0.0 : std::sqrt(sum / static_cast<double>(points_mm.size()));
}

}  // namespace

void SphereFitOptions::Check() const {
  if (known_radius_mm && !(std::isfinite(*known_radius_mm) && *known_radius_mm > 0.0)) {
    throw std::invalid_argument("sphere fit: known_radius_mm must be a positive number");
  }
  if (!(huber_threshold_sigmas >= 0.0)) throw std::invalid_argument("sphere fit: huber_threshold_sigmas must be >= 0");
  if (max_iterations < 1) throw std::invalid_argument("sphere fit: max_iterations must be >= 1");
}

void check_finite_points(const std::vector<Vector3>& points_mm, const std::string& what) {
  for (std::size_t i = 0; i < points_mm.size(); ++i) {
    if (!points_mm[i].allFinite()) {
      throw std::invalid_argument(what + ": point " + std::to_string(i) + " is not finite");
    }
  }
}

double robust_sigma(std::vector<double> residuals) {
  if (residuals.empty()) return 0.0;
  for (double& r : residuals) r = std::abs(r);
  const auto middle = residuals.begin() + static_cast<std::ptrdiff_t>(residuals.size() / 2);
  std::nth_element(residuals.begin(), middle, residuals.end());
  return 1.4826 * *middle;
}

SphereFitReport fit_sphere_algebraic(const std::vector<Vector3>& points_mm) {
  if (points_mm.size() < 4) throw std::invalid_argument("sphere fit: needs at least 4 points");
  check_finite_points(points_mm, "sphere fit");
  // Centre the data first so the linear system is well scaled.
  Vector3 mean = Vector3::Zero();
  for (const auto& p : points_mm) mean += p;
  mean /= static_cast<double>(points_mm.size());
  Eigen::MatrixXd a(points_mm.size(), 4);
  Eigen::VectorXd b(points_mm.size());
  for (std::size_t i = 0; i < points_mm.size(); ++i) {
    const Vector3 q = points_mm[i] - mean;
    a.row(static_cast<Eigen::Index>(i)) << 2.0 * q.x(), 2.0 * q.y(), 2.0 * q.z(), 1.0;
    b(static_cast<Eigen::Index>(i)) = q.squaredNorm();
  }
  const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  if (qr.rank() < 4) throw std::invalid_argument("sphere fit: points are degenerate (coplanar or repeated)");
  const Eigen::Vector4d x = qr.solve(b);
  SphereFitReport report;
  report.center_mm = mean + x.head<3>();
  const double radius_squared = x(3) + x.head<3>().squaredNorm();
  if (!(radius_squared > 0.0)) throw std::invalid_argument("sphere fit: degenerate points (no real sphere)");
  report.radius_mm = std::sqrt(radius_squared);
  report.num_points = points_mm.size();
  report.rms_residual_mm = rms_of_residuals(points_mm, report.center_mm, report.radius_mm,
                                            std::numeric_limits<double>::infinity(), &report.num_inliers);
  report.converged = true;
  return report;
}

SphereFitReport fit_sphere(const std::vector<Vector3>& points_mm, const SphereFitOptions& options) {
  options.Check();
  const std::size_t needed = std::max<std::size_t>(options.min_points, options.known_radius_mm ? 3 : 4);
  if (points_mm.size() < needed) {
    throw std::invalid_argument("sphere fit: needs at least " + std::to_string(needed) + " points, got " +
                                std::to_string(points_mm.size()));
  }
  check_finite_points(points_mm, "sphere fit");
  SphereFitReport initial = fit_sphere_algebraic(points_mm);
  double center[3] = {initial.center_mm.x(), initial.center_mm.y(), initial.center_mm.z()};
  double radius = options.known_radius_mm ? *options.known_radius_mm : initial.radius_mm;

  ceres::Solver::Options solver_options;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.num_threads = 1;
  solver_options.logging_type = ceres::SILENT;

  auto solve = [&](bool robust, double huber_threshold_mm) {
    ceres::Problem problem;
    for (const auto& p : points_mm) {
      problem.AddResidualBlock(SphereDistanceCost::Create(p),
                               robust ? new ceres::HuberLoss(huber_threshold_mm) : nullptr, center, &radius);
    }
    if (options.known_radius_mm) problem.SetParameterBlockConstant(&radius);
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
    return summary.IsSolutionUsable() && summary.termination_type == ceres::CONVERGENCE;
  };

  bool converged = solve(false, 0.0);
  double threshold = std::numeric_limits<double>::infinity();
  if (options.huber_threshold_sigmas > 0.0) {
    std::vector<double> residuals;
    residuals.reserve(points_mm.size());
    const Vector3 c(center[0], center[1], center[2]);
    for (const auto& p : points_mm) residuals.push_back((p - c).norm() - radius);
    const double sigma = robust_sigma(residuals);
    if (sigma > 0.0) {
      threshold = options.huber_threshold_sigmas * sigma;
      converged = solve(true, threshold);
    }
  }
  SphereFitReport report;
  report.center_mm = Vector3(center[0], center[1], center[2]);
  report.radius_mm = radius;
  report.num_points = points_mm.size();
  report.rms_residual_mm = rms_of_residuals(points_mm, report.center_mm, radius, threshold, &report.num_inliers);
  report.converged = converged;
  return report;
}

}  // namespace scancell::calib
