#include "calib/circle_fit.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "calib/plane_fit.h"
#include "calib/sphere_fit.h"

namespace scancell::calib {

namespace {

struct Circle2dDistanceCost {
  explicit Circle2dDistanceCost(const Eigen::Vector2d& point_mm) : point_mm_(point_mm) {}
  template <typename T>
  bool operator()(const T* center, const T* radius, T* residual) const {
    const T dx = T(point_mm_.x()) - center[0];
    const T dy = T(point_mm_.y()) - center[1];
    residual[0] = ceres::sqrt(dx * dx + dy * dy) - radius[0];
    return true;
  }
  static ceres::CostFunction* Create(const Eigen::Vector2d& point_mm) {
    return new ceres::AutoDiffCostFunction<Circle2dDistanceCost, 1, 2, 1>(new Circle2dDistanceCost(point_mm));
  }

 private:
  Eigen::Vector2d point_mm_;
};

// Distance of a point to a circle in space, as two components: out of the plane, and in the plane.
struct Circle3dDistanceCost {
  explicit Circle3dDistanceCost(const Vector3& point_mm) : point_mm_(point_mm) {}
  template <typename T>
  bool operator()(const T* center, const T* normal, const T* radius, T* residual) const {
    const T d[3] = {T(point_mm_.x()) - center[0], T(point_mm_.y()) - center[1], T(point_mm_.z()) - center[2]};
    const T height = d[0] * normal[0] + d[1] * normal[1] + d[2] * normal[2];
    const T in_plane[3] = {d[0] - height * normal[0], d[1] - height * normal[1], d[2] - height * normal[2]};
    // A tiny floor keeps the derivative finite for a point at the centre (never a real profile point).
    const T rho =
        ceres::sqrt(in_plane[0] * in_plane[0] + in_plane[1] * in_plane[1] + in_plane[2] * in_plane[2] + T(1e-24));
    residual[0] = height;
    residual[1] = rho - radius[0];
    return true;
  }
  static ceres::CostFunction* Create(const Vector3& point_mm) {
    return new ceres::AutoDiffCostFunction<Circle3dDistanceCost, 2, 3, 3, 1>(new Circle3dDistanceCost(point_mm));
  }

 private:
  Vector3 point_mm_;
};

ceres::Solver::Options small_problem_options(int max_iterations) {
  ceres::Solver::Options options;
  options.max_num_iterations = max_iterations;
  options.linear_solver_type = ceres::DENSE_QR;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  return options;
}

}  // namespace

void CircleFitOptions::Check() const {
  if (!(huber_threshold_sigmas >= 0.0)) throw std::invalid_argument("circle fit: huber_threshold_sigmas must be >= 0");
  if (max_iterations < 1) throw std::invalid_argument("circle fit: max_iterations must be >= 1");
}

Circle2d fit_circle_2d(const std::vector<Eigen::Vector2d>& points_mm, const CircleFitOptions& options) {
  options.Check();
  if (points_mm.size() < 3) throw std::invalid_argument("circle fit: needs at least 3 points");
  for (const auto& p : points_mm) {
    if (!p.allFinite()) throw std::invalid_argument("circle fit: a point is not finite");
  }
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& p : points_mm) mean += p;
  mean /= static_cast<double>(points_mm.size());
  // Kåsa: |q|² = 2 c·q + (r² − |c|²), linear in (c, k).
  Eigen::MatrixXd a(points_mm.size(), 3);
  Eigen::VectorXd b(points_mm.size());
  double scale = 0.0;
  for (const auto& p : points_mm) scale = std::max(scale, (p - mean).norm());
  if (!(scale > 0.0)) throw std::invalid_argument("circle fit: all points coincide");
  for (std::size_t i = 0; i < points_mm.size(); ++i) {
    const Eigen::Vector2d q = (points_mm[i] - mean) / scale;
    a.row(static_cast<Eigen::Index>(i)) << 2.0 * q.x(), 2.0 * q.y(), 1.0;
    b(static_cast<Eigen::Index>(i)) = q.squaredNorm();
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  qr.setThreshold(1e-9);
  if (qr.rank() < 3) throw std::invalid_argument("circle fit: points are collinear");
  const Eigen::Vector3d x = qr.solve(b);
  double center[2] = {mean.x() + scale * x(0), mean.y() + scale * x(1)};
  double radius = scale * std::sqrt(std::max(0.0, x(2) + x.head<2>().squaredNorm()));

  const ceres::Solver::Options solver_options = small_problem_options(options.max_iterations);
  auto solve = [&](double huber_threshold_mm) {
    ceres::Problem problem;
    for (const auto& p : points_mm) {
      problem.AddResidualBlock(Circle2dDistanceCost::Create(p),
                               huber_threshold_mm > 0.0 ? new ceres::HuberLoss(huber_threshold_mm) : nullptr, center,
                               &radius);
    }
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &problem, &summary);
  };
  auto residuals = [&] {
    std::vector<double> r;
    for (const auto& p : points_mm) r.push_back((p - Eigen::Vector2d(center[0], center[1])).norm() - radius);
    return r;
  };
  if (points_mm.size() > 3) solve(0.0);
  if (options.huber_threshold_sigmas > 0.0 && points_mm.size() >= 6) {
    const double sigma = robust_sigma(residuals());
    if (sigma > 0.0) solve(options.huber_threshold_sigmas * sigma);
  }
  Circle2d circle;
  circle.center_mm = Eigen::Vector2d(center[0], center[1]);
  circle.radius_mm = radius;
  double sum = 0.0;
  for (double r : residuals()) sum += r * r;
  circle.rms_residual_mm = std::sqrt(sum / static_cast<double>(points_mm.size()));
  return circle;
}

Circle3d fit_circle_3d(const std::vector<Vector3>& points_mm, const CircleFitOptions& options) {
  options.Check();
  if (points_mm.size() < 3) throw std::invalid_argument("circle fit: needs at least 3 points");
  check_finite_points(points_mm, "circle fit");
  // The initial plane from the plain least-squares plane fit (it throws for collinear points); the
  // circle's geometric refinement below re-estimates the normal.
  const PlaneFitReport plane = fit_plane(points_mm);
  const Vector3 centroid = plane.centroid_mm;
  const Vector3 normal = plane.plane.normal;
  // Circle in the initial plane, in an orthonormal basis (u, v) of it.
  const Vector3 u = normal.unitOrthogonal();
  const Vector3 v = normal.cross(u);
  std::vector<Eigen::Vector2d> in_plane;
  in_plane.reserve(points_mm.size());
  for (const auto& p : points_mm) in_plane.emplace_back((p - centroid).dot(u), (p - centroid).dot(v));
  CircleFitOptions plain = options;
  plain.huber_threshold_sigmas = 0.0;
  const Circle2d circle2d = fit_circle_2d(in_plane, plain);

  double center[3];
  Eigen::Map<Vector3>{center} = centroid + circle2d.center_mm.x() * u + circle2d.center_mm.y() * v;
  double unit_normal[3] = {normal.x(), normal.y(), normal.z()};
  double radius = circle2d.radius_mm;

  auto residual_norms = [&] {
    std::vector<double> r;
    const Vector3 c(center[0], center[1], center[2]);
    const Vector3 n(unit_normal[0], unit_normal[1], unit_normal[2]);
    for (const auto& p : points_mm) {
      const Vector3 d = p - c;
      const double h = n.dot(d);
      r.push_back(std::hypot(h, (d - h * n).norm() - radius));
    }
    return r;
  };
  // Three or four points determine the plane and circle exactly: nothing to refine.
  if (points_mm.size() > 4) {
    const ceres::Solver::Options solver_options = small_problem_options(options.max_iterations);
    auto solve = [&](double huber_threshold_mm) {
      ceres::Problem problem;
      for (const auto& p : points_mm) {
        problem.AddResidualBlock(Circle3dDistanceCost::Create(p),
                                 huber_threshold_mm > 0.0 ? new ceres::HuberLoss(huber_threshold_mm) : nullptr, center,
                                 unit_normal, &radius);
      }
      problem.SetManifold(unit_normal, new ceres::SphereManifold<3>());
      ceres::Solver::Summary summary;
      ceres::Solve(solver_options, &problem, &summary);
    };
    solve(0.0);
    if (options.huber_threshold_sigmas > 0.0 && points_mm.size() >= 6) {
      const double sigma = robust_sigma(residual_norms());
      // Huber on the squared norm of the 2-vector residual: threshold on the distance itself.
      if (sigma > 0.0) solve(options.huber_threshold_sigmas * sigma);
    }
  }
  Circle3d circle;
  circle.center_mm = Vector3(center[0], center[1], center[2]);
  circle.normal = Vector3(unit_normal[0], unit_normal[1], unit_normal[2]).normalized();
  circle.radius_mm = radius;
  circle.num_points = points_mm.size();
  double sum = 0.0;
  for (double r : residual_norms()) sum += r * r;
  circle.rms_residual_mm = std::sqrt(sum / static_cast<double>(points_mm.size()));
  return circle;
}

std::array<Vector3, 2> sphere_centers_from_profile_circle(const Circle3d& circle, double sphere_radius_mm) {
  const double half_height =
      std::sqrt(std::max(0.0, sphere_radius_mm * sphere_radius_mm - circle.radius_mm * circle.radius_mm));
  return {circle.center_mm + half_height * circle.normal, circle.center_mm - half_height * circle.normal};
}

}  // namespace scancell::calib
