#include "geometry/rigid_transform.h"

#include <gtest/gtest.h>

#include <random>

namespace scancell::geometry {
namespace {

TEST(RigidTransform, ComposesInAFromBOrder) {
  const Isometry3 base_from_flange =
      make_isometry(Matrix3(Eigen::AngleAxisd(0.3, Vector3::UnitZ())), Vector3(100, 0, 50));
  const Isometry3 flange_from_scanner = make_isometry(Matrix3::Identity(), Vector3(0, 0, 200));
  const Isometry3 base_from_scanner = base_from_flange * flange_from_scanner;
  // The scanner origin lies 200 mm along the flange's z, which the rotation about z leaves alone.
  EXPECT_TRUE(base_from_scanner.translation().isApprox(Vector3(100, 0, 250)));
}

TEST(RigidTransform, RotationAboutZIsCounterClockwise) {
  const Vector3 turned = rotation_about_z(radians_from_degrees(90)) * Vector3(1, 0, 0);
  EXPECT_NEAR(turned.x(), 0.0, 1e-12);
  EXPECT_NEAR(turned.y(), 1.0, 1e-12);
}

// The turntable convention: a point fixed on the table turns counter-clockwise about the table's z axis, which
// stands where base_from_table puts it.
TEST(RigidTransform, ATurnedTableCarriesItsPointsCounterClockwiseAboutItsAxis) {
  const Isometry3 base_from_table =
      make_isometry(Matrix3(Eigen::AngleAxisd(0.4, Vector3(0.1, -0.2, 1.0).normalized())), Vector3(1400, 800, 400));
  const Vector3 on_table(120, 0, 30);
  const Vector3 turned = base_from_turned_table(base_from_table, radians_from_degrees(90)) * on_table;
  EXPECT_TRUE((base_from_table.inverse() * turned).isApprox(Vector3(0, 120, 30), 1e-9));
  // The axis itself does not move, and a full turn comes back.
  const Vector3 on_axis = base_from_table * Vector3(0, 0, 77);
  EXPECT_TRUE((base_from_turned_table(base_from_table, 1.3) * Vector3(0, 0, 77)).isApprox(on_axis, 1e-12));
  EXPECT_TRUE((base_from_turned_table(base_from_table, 2 * kPi) * on_table).isApprox(base_from_table * on_table, 1e-9));
}

TEST(RigidTransform, RotationAboutLineKeepsPointsOnTheLine) {
  const Vector3 point(10, -20, 5);
  const Vector3 axis(0.1, 0.2, 1.0);
  const Isometry3 rotation = rotation_about_line(point, axis, 1.2);
  EXPECT_TRUE((rotation * (point + 3.0 * axis)).isApprox(point + 3.0 * axis, 1e-12));
  const Vector3 off(50, 0, 0);
  EXPECT_NEAR((rotation * off - point).norm(), (off - point).norm(), 1e-9);
}

TEST(RigidTransform, ProperRotationCheckRejectsReflections) {
  Matrix3 reflection = Matrix3::Identity();
  reflection(2, 2) = -1;
  EXPECT_FALSE(is_proper_rotation(reflection));
  EXPECT_TRUE(is_proper_rotation(Matrix3(Eigen::AngleAxisd(0.7, Vector3(1, 2, 3).normalized()))));
  EXPECT_THROW(nearest_rotation(reflection), std::invalid_argument);
}

TEST(RigidTransform, NearestRotationRepairsSmallNoise) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 1e-3);
  const Matrix3 truth(Eigen::AngleAxisd(0.5, Vector3(0, 1, 1).normalized()));
  Matrix3 noisy = truth;
  for (int i = 0; i < 9; ++i) noisy.data()[i] += noise(rng);
  const Matrix3 repaired = nearest_rotation(noisy);
  EXPECT_TRUE(is_proper_rotation(repaired, 1e-12));
  EXPECT_LT(Eigen::AngleAxisd(truth.transpose() * repaired).angle(), 5e-3);
}

TEST(RigidTransform, DifferenceMeasuresTranslationAndAngle) {
  const Isometry3 a = make_isometry(Matrix3::Identity(), Vector3(1, 2, 3));
  const Isometry3 b = make_isometry(Matrix3(Eigen::AngleAxisd(0.01, Vector3::UnitX())), Vector3(1, 2, 4));
  const TransformDifference d = difference(a, b);
  EXPECT_NEAR(d.translation_mm, 1.0, 1e-12);
  EXPECT_NEAR(d.rotation_rad, 0.01, 1e-12);
}

}  // namespace
}  // namespace scancell::geometry
