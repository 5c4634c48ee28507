#include "calib/plane_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace scancell::calib {
namespace {

const Eigen::Vector3d kNormal = Eigen::Vector3d(0.9398, 0.0044, 0.3416).normalized();
constexpr double kOffsetMm = 4.46;

// Points on the plane kNormal·x + kOffsetMm = 0 over a 40 x 30 mm patch, with Gaussian noise along the
// normal of sigma_mm.
std::vector<Eigen::Vector3d> plane_points(std::mt19937& random, int count, double sigma_mm) {
  const Eigen::Vector3d u = kNormal.unitOrthogonal();
  const Eigen::Vector3d v = kNormal.cross(u);
  std::uniform_real_distribution<double> s(-20.0, 20.0), t(-15.0, 15.0);
  std::normal_distribution<double> noise(0.0, sigma_mm);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < count; ++i) {
    points.push_back(-kOffsetMm * kNormal + s(random) * u + t(random) * v + noise(random) * kNormal);
  }
  return points;
}

TEST(PlaneFit, ExactPointsGiveTheExactPlane) {
  std::mt19937 random(1);
  const auto report = fit_plane(plane_points(random, 50, 0.0));
  EXPECT_LT((report.plane.normal - kNormal).norm(), 1e-12);
  EXPECT_NEAR(report.plane.offset_mm, kOffsetMm, 1e-12);
  EXPECT_LT(report.rms_mm, 1e-12);
  EXPECT_EQ(report.point_count, 50);
}

TEST(PlaneFit, NoisyPointsAreWithinTheExpectedError) {
  std::mt19937 random(2);
  const double sigma_mm = 0.01;
  const auto report = fit_plane(plane_points(random, 2000, sigma_mm));
  // Offset error ~ sigma/sqrt(n) = 2.2e-4 mm; normal error ~ sigma/(sqrt(n) * 11.5 mm) ~ 2e-5.
  EXPECT_NEAR(report.plane.offset_mm, kOffsetMm, 1e-3);
  EXPECT_LT((report.plane.normal - kNormal).norm(), 1e-4);
  EXPECT_NEAR(report.rms_mm, sigma_mm, 0.1 * sigma_mm);
}

TEST(PlaneFit, OrientationChoosesTheNormalsSign) {
  std::mt19937 random(3);
  const auto points = plane_points(random, 20, 0.0);
  PlaneFitOptions options;
  options.orientation = -kNormal;
  const auto report = fit_plane(points, options);
  EXPECT_LT((report.plane.normal + kNormal).norm(), 1e-12);
  EXPECT_NEAR(report.plane.offset_mm, -kOffsetMm, 1e-12);
}

TEST(PlaneFit, DegenerateInputIsRefused) {
  EXPECT_THROW(fit_plane({{0, 0, 0}, {1, 0, 0}}), std::invalid_argument);
  EXPECT_THROW(fit_plane({{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}}), std::invalid_argument);
  EXPECT_THROW(fit_plane({{0, 0, 0}, {1, 0, 0}, {0, NAN, 0}}), std::invalid_argument);
  EXPECT_THROW(fit_plane_weighted({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {1, 1}), std::invalid_argument);
}

TEST(PlaneFitRobust, OutliersDoNotMoveThePlane) {
  std::mt19937 random(4);
  const double sigma_mm = 0.01;
  auto points = plane_points(random, 1000, sigma_mm);
  // 30 % gross outliers off the plane (reflections, points off the block), all on one side.
  std::uniform_real_distribution<double> off(0.2, 3.0);
  for (size_t i = 0; i < 300; ++i) points[i] += off(random) * kNormal;
  const auto plain = fit_plane(points);
  const auto robust = fit_plane_robust(points);
  EXPECT_GT(std::abs(plain.plane.offset_mm - kOffsetMm), 0.1);  // least squares is pulled away
  EXPECT_NEAR(robust.plane.offset_mm, kOffsetMm, 2e-3);
  EXPECT_LT((robust.plane.normal - kNormal).norm(), 2e-4);
  EXPECT_NEAR(robust.inlier_count, 700, 10);
  EXPECT_NEAR(robust.inlier_rms_mm, sigma_mm, 0.15 * sigma_mm);
  EXPECT_NEAR(robust.robust_sigma_mm, sigma_mm * 1.6, sigma_mm);  // the median is taken over all points
  EXPECT_TRUE(robust.converged);
}

TEST(PlaneFitRobust, WithoutOutliersMatchesLeastSquares) {
  std::mt19937 random(5);
  const auto points = plane_points(random, 500, 0.02);
  RobustPlaneFitOptions options;
  options.outlier_sigmas = 100.0;  // keep every point in the final refit
  const auto robust = fit_plane_robust(points, options);
  const auto plain = fit_plane(points);
  EXPECT_LT((robust.plane.normal - plain.plane.normal).norm(), 1e-12);
  EXPECT_NEAR(robust.plane.offset_mm, plain.plane.offset_mm, 1e-12);
  EXPECT_EQ(robust.inlier_count, 500);
}

TEST(PlaneFitRobust, BadOptionsAreRefused) {
  RobustPlaneFitOptions options;
  options.huber_threshold_mm = -1.0;
  EXPECT_THROW(fit_plane_robust({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, options), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::calib
