#include "calib/plane_fit.h"

#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

namespace scancell::calib {
namespace {

double median_of(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const size_t middle = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + middle, values.end());
  return values[middle];
}

void orient(FittedPlane& plane, const PlaneFitOptions& options) {
  double sign = 1.0;
  if (options.orientation.squaredNorm() > 0.0) {
    sign = plane.normal.dot(options.orientation) < 0.0 ? -1.0 : 1.0;
  } else {
    Eigen::Index largest = 0;
    plane.normal.cwiseAbs().maxCoeff(&largest);
    sign = plane.normal(largest) < 0.0 ? -1.0 : 1.0;
  }
  plane.normal *= sign;
  plane.offset_mm *= sign;
}

// Residual statistics of `plane` over all points; inliers are those within `threshold_mm`.
void fill_statistics(const std::vector<Eigen::Vector3d>& points, double threshold_mm, PlaneFitReport& report) {
  std::vector<double> absolute(points.size());
  double sum_squares = 0.0, inlier_sum_squares = 0.0;
  int inliers = 0;
  report.max_abs_mm = 0.0;
  for (size_t i = 0; i < points.size(); ++i) {
    absolute[i] = std::abs(report.plane.signed_distance_mm(points[i]));
    sum_squares += absolute[i] * absolute[i];
    report.max_abs_mm = std::max(report.max_abs_mm, absolute[i]);
    if (absolute[i] <= threshold_mm) {
      ++inliers;
      inlier_sum_squares += absolute[i] * absolute[i];
    }
  }
  report.point_count = static_cast<int>(points.size());
  report.inlier_count = inliers;
  report.inlier_threshold_mm = threshold_mm;
  report.rms_mm = std::sqrt(sum_squares / std::max<size_t>(1, points.size()));
  report.inlier_rms_mm = inliers > 0 ? std::sqrt(inlier_sum_squares / inliers) : 0.0;
  report.robust_sigma_mm = 1.4826 * median_of(absolute);
}

void check_points(const std::vector<Eigen::Vector3d>& points) {
  if (points.size() < 3) throw std::invalid_argument("plane fit: needs at least 3 points");
  for (const auto& point : points) {
    if (!point.allFinite()) throw std::invalid_argument("plane fit: a point is not finite");
  }
}

// The weighted centroid + SVD plane, without statistics.
PlaneFitReport solve_weighted(const std::vector<Eigen::Vector3d>& points, const std::vector<double>& weights,
                              const PlaneFitOptions& options) {
  double weight_sum = 0.0;
  int non_zero = 0;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < points.size(); ++i) {
    if (!(weights[i] >= 0.0) || !std::isfinite(weights[i])) {
      throw std::invalid_argument("plane fit: weights must be finite and >= 0");
    }
    weight_sum += weights[i];
    centroid += weights[i] * points[i];
    if (weights[i] > 0.0) ++non_zero;
  }
  if (non_zero < 3) throw std::invalid_argument("plane fit: fewer than 3 points with non-zero weight");
  centroid /= weight_sum;
  Eigen::MatrixXd centred(static_cast<Eigen::Index>(points.size()), 3);
  for (size_t i = 0; i < points.size(); ++i) {
    centred.row(static_cast<Eigen::Index>(i)) = std::sqrt(weights[i]) * (points[i] - centroid).transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeThinV);
  const Eigen::Vector3d singular = svd.singularValues();
  if (!(singular(1) > 1e-9 * std::max(1.0, singular(0)))) {
    throw std::invalid_argument("plane fit: the points are (nearly) collinear, no unique plane");
  }
  PlaneFitReport report;
  report.plane.normal = svd.matrixV().col(2).normalized();
  report.plane.offset_mm = -report.plane.normal.dot(centroid);
  orient(report.plane, options);
  report.centroid_mm = centroid;
  report.singular_values = singular;
  return report;
}

}  // namespace

void RobustPlaneFitOptions::Check() const {
  const bool finite = std::isfinite(huber_threshold_mm) && std::isfinite(ransac_inlier_threshold_mm) &&
                      std::isfinite(tolerance) && std::isfinite(outlier_sigmas);
  if (!finite || huber_threshold_mm < 0.0 || ransac_inlier_threshold_mm < 0.0 || ransac_iterations < 1 ||
      max_iterations < 1 || tolerance < 0.0 || outlier_sigmas <= 0.0) {
    throw std::invalid_argument("robust plane fit options: thresholds >= 0, iterations >= 1, outlier_sigmas > 0");
  }
  plane.Check();
}

PlaneFitReport fit_plane_weighted(const std::vector<Eigen::Vector3d>& points_mm, const std::vector<double>& weights,
                                  const PlaneFitOptions& options) {
  check_points(points_mm);
  if (weights.size() != points_mm.size()) throw std::invalid_argument("plane fit: one weight per point");
  PlaneFitReport report = solve_weighted(points_mm, weights, options);
  fill_statistics(points_mm, std::numeric_limits<double>::infinity(), report);
  report.inlier_threshold_mm = 0.0;
  return report;
}

PlaneFitReport fit_plane(const std::vector<Eigen::Vector3d>& points_mm, const PlaneFitOptions& options) {
  return fit_plane_weighted(points_mm, std::vector<double>(points_mm.size(), 1.0), options);
}

PlaneFitReport fit_plane_robust(const std::vector<Eigen::Vector3d>& points_mm, const RobustPlaneFitOptions& options) {
  options.Check();
  check_points(points_mm);
  const size_t count = points_mm.size();
  std::vector<double> weights(count, 1.0);
  auto residuals_of = [&](const FittedPlane& plane) {
    std::vector<double> absolute(count);
    for (size_t i = 0; i < count; ++i) absolute[i] = std::abs(plane.signed_distance_mm(points_mm[i]));
    return absolute;
  };

  FittedPlane start;
  if (options.ransac_start && count > 3) {
    // RANSAC by minimal samples, scored by the median residual (LMedS-like, so no threshold is needed up
    // front); then the inliers of the best sample give the start.
    std::mt19937 random(options.random_seed);
    std::uniform_int_distribution<size_t> pick(0, count - 1);
    double best_median = std::numeric_limits<double>::infinity();
    for (int iteration = 0; iteration < options.ransac_iterations; ++iteration) {
      const size_t a = pick(random), b = pick(random), c = pick(random);
      const Eigen::Vector3d normal = (points_mm[b] - points_mm[a]).cross(points_mm[c] - points_mm[a]);
      if (!(normal.norm() > 1e-12)) continue;
      FittedPlane candidate;
      candidate.normal = normal.normalized();
      candidate.offset_mm = -candidate.normal.dot(points_mm[a]);
      const double median = median_of(residuals_of(candidate));
      if (median < best_median) {
        best_median = median;
        start = candidate;
      }
    }
    if (!std::isfinite(best_median)) throw std::invalid_argument("plane fit: every sample was degenerate");
    const double threshold = options.ransac_inlier_threshold_mm > 0.0 ? options.ransac_inlier_threshold_mm
                                                                      : std::max(1e-9, 3.0 * 1.4826 * best_median);
    const auto absolute = residuals_of(start);
    for (size_t i = 0; i < count; ++i) weights[i] = absolute[i] <= threshold ? 1.0 : 0.0;
  }
  PlaneFitReport report = solve_weighted(points_mm, weights, options.plane);

  // Huber IRLS: weight 1 inside the threshold, threshold/|r| outside (the Huber ψ(r)/r).
  const double threshold_mm = options.huber_threshold_mm > 0.0
                                  ? options.huber_threshold_mm
                                  : std::max(1e-12, 1.345 * 1.4826 * median_of(residuals_of(report.plane)));
  report.converged = false;
  int iteration = 0;
  for (; iteration < options.max_iterations; ++iteration) {
    const auto absolute = residuals_of(report.plane);
    for (size_t i = 0; i < count; ++i) weights[i] = absolute[i] <= threshold_mm ? 1.0 : threshold_mm / absolute[i];
    const PlaneFitReport next = solve_weighted(points_mm, weights, options.plane);
    const double change =
        (next.plane.normal - report.plane.normal).norm() + std::abs(next.plane.offset_mm - report.plane.offset_mm);
    report = next;
    if (change <= options.tolerance) {
      report.converged = true;
      break;
    }
  }
  // Final least-squares refit on the points within outlier_sigmas robust sigmas: an unbiased estimate
  // with the outliers out.
  const auto absolute = residuals_of(report.plane);
  const double sigma = std::max(1e-12, 1.4826 * median_of(absolute));
  const double inlier_threshold = options.outlier_sigmas * sigma;
  for (size_t i = 0; i < count; ++i) weights[i] = absolute[i] <= inlier_threshold ? 1.0 : 0.0;
  const bool converged = report.converged;
  report = solve_weighted(points_mm, weights, options.plane);
  report.converged = converged;
  report.iterations = iteration + 1;
  fill_statistics(points_mm, inlier_threshold, report);
  return report;
}

}  // namespace scancell::calib
