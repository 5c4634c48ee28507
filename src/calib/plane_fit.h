#pragma once
// Planes through 3D points: least squares by centroid + SVD (the total-least-squares plane: it minimises
// the orthogonal distances, unlike the z = ax + by + c regression), and a robust version for data with
// outliers (Huber-weighted IRLS, optionally after a RANSAC start). Used for the laser plane (paper eq. 11)
// and by the other fits (circle plane, turntable).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

namespace scancell::calib {

// n·x + d = 0 with |n| = 1.
struct FittedPlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double offset_mm = 0.0;

  double signed_distance_mm(const Eigen::Vector3d& point_mm) const { return normal.dot(point_mm) + offset_mm; }
};

struct PlaneFitReport {
  FittedPlane plane;
  Eigen::Vector3d centroid_mm = Eigen::Vector3d::Zero();  // (weighted) centroid; lies on the plane
  int point_count = 0;
  int inlier_count = 0;  // points with |residual| <= the inlier threshold (all, for a plain fit)
  double inlier_threshold_mm = 0.0;
  // Orthogonal residual statistics over all points and over the inliers.
  double rms_mm = 0.0;
  double max_abs_mm = 0.0;
  double inlier_rms_mm = 0.0;
  double robust_sigma_mm = 0.0;  // 1.4826 * median |residual|
  // Singular values of the centred points, descending: s[1]/s[0] near 0 means nearly collinear points.
  Eigen::Vector3d singular_values = Eigen::Vector3d::Zero();
  int iterations = 0;  // IRLS iterations (0 for the plain fit)
  bool converged = true;
};

struct PlaneFitOptions {
  // The normal's sign is free: it is chosen so that normal·orientation >= 0. A zero vector makes the
  // normal's largest-magnitude component positive.
  Eigen::Vector3d orientation = Eigen::Vector3d::Zero();
  void Check() const {}
};

struct RobustPlaneFitOptions {
  PlaneFitOptions plane;
  // Huber threshold in mm; 0 picks 1.345 robust sigmas of the least-squares (or RANSAC) residuals, the
  // threshold with 95 % efficiency under Gaussian noise.
  double huber_threshold_mm = 0.0;
  // Start from RANSAC on minimal 3-point samples rather than from the plain least-squares plane: needed
  // when more than ~20 % of the points are outliers, where the least-squares start is already biased.
  bool ransac_start = true;
  int ransac_iterations = 300;
  // RANSAC inlier distance in mm; 0 picks 3 robust sigmas of the best sample (bounded below by 1e-9).
  double ransac_inlier_threshold_mm = 0.0;
  std::uint32_t random_seed = 1;  // RANSAC is seeded: the same input gives the same plane
  int max_iterations = 50;        // IRLS
  double tolerance = 1e-12;       // IRLS stops when the normal and offset change less than this
  // Points beyond this many robust sigmas count as outliers in the report (and get weight 0 at the end).
  double outlier_sigmas = 4.0;
  // Throws std::invalid_argument on a negative or non-finite value.
  void Check() const;
};

// Least-squares plane. Throws std::invalid_argument for fewer than 3 points, non-finite points or
// (nearly) collinear points.
PlaneFitReport fit_plane(const std::vector<Eigen::Vector3d>& points_mm, const PlaneFitOptions& options = {});
// Weighted least squares (weights >= 0, at least 3 non-zero).
PlaneFitReport fit_plane_weighted(const std::vector<Eigen::Vector3d>& points_mm, const std::vector<double>& weights,
                                  const PlaneFitOptions& options = {});
// Robust plane: RANSAC start (optional), then Huber IRLS, then a final least-squares refit on the points
// within outlier_sigmas.
PlaneFitReport fit_plane_robust(const std::vector<Eigen::Vector3d>& points_mm,
                                const RobustPlaneFitOptions& options = {});

}  // namespace scancell::calib
