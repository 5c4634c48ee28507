#include "geometry/abb_pose.h"

#include <gtest/gtest.h>

#include <random>

namespace scancell::geometry {
namespace {

TEST(AbbPose, QuaternionIsWFirst) {
  // abb-link.md: at zero joints the IRB 4400's tool0 has q = [0.7071, 0, 0.7071, 0], a quarter turn about
  // base y, so the flange's z points along base x.
  const Isometry3 flange = isometry_from_abb_pose({1220, 0, 1720, 0.7071068, 0, 0.7071068, 0});
  EXPECT_TRUE((flange.linear() * Vector3::UnitZ()).isApprox(Vector3::UnitX(), 1e-6));
  EXPECT_TRUE(flange.translation().isApprox(Vector3(1220, 0, 1720)));
}

TEST(AbbPose, J5At45DegreesGivesTheDocumentedQuaternion) {
  // With J5 = 45° the flange tilts a further 45° about y: q = [0.3827, 0, 0.9239, 0] (abb-link.md).
  const Matrix3 rotation = rotation_from_euler_zyx(0, radians_from_degrees(135), 0);
  const AbbPose pose = abb_pose_from_isometry(make_isometry(rotation, Vector3::Zero()));
  EXPECT_NEAR(pose.q1, 0.3827, 1e-4);
  EXPECT_NEAR(pose.q2, 0.0, 1e-12);
  EXPECT_NEAR(pose.q3, 0.9239, 1e-4);
  EXPECT_NEAR(pose.q4, 0.0, 1e-12);
}

TEST(AbbPose, RoundTripsThroughIsometry) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> coordinate(-2000, 2000);
  for (int i = 0; i < 100; ++i) {
    const Quaternion q = Quaternion::UnitRandom();
    const Isometry3 transform = make_isometry(q, Vector3(coordinate(rng), coordinate(rng), coordinate(rng)));
    const AbbPose pose = abb_pose_from_isometry(transform);
    EXPECT_GE(pose.q1, 0.0);
    EXPECT_TRUE(isometry_from_abb_pose(pose).isApprox(transform, 1e-12));
  }
}

TEST(AbbPose, RefusesBadQuaternionsAndNaN) {
  EXPECT_THROW(isometry_from_abb_pose({0, 0, 0, 1.01, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(isometry_from_abb_pose({NAN, 0, 0, 1, 0, 0, 0}), std::invalid_argument);
  EXPECT_EQ(check_abb_pose({0, 0, 0, 1.0005, 0, 0, 0}), "");  // within the controller's 1e-3
}

TEST(AbbPose, EulerZyxIsRzRyRx) {
  const double z = 0.3, y = -0.4, x = 1.1;
  const Matrix3 expected = Matrix3(Eigen::AngleAxisd(z, Vector3::UnitZ())) *
                           Matrix3(Eigen::AngleAxisd(y, Vector3::UnitY())) *
                           Matrix3(Eigen::AngleAxisd(x, Vector3::UnitX()));
  EXPECT_TRUE(rotation_from_euler_zyx(z, y, x).isApprox(expected, 1e-15));
  const EulerZyx angles = euler_zyx_from_rotation(expected);
  EXPECT_NEAR(angles.anglez_rad, z, 1e-12);
  EXPECT_NEAR(angles.angley_rad, y, 1e-12);
  EXPECT_NEAR(angles.anglex_rad, x, 1e-12);
}

TEST(AbbPose, EulerZyxRoundTripsIncludingGimbalLock) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> angle(-kPi, kPi);
  for (int i = 0; i < 200; ++i) {
    const Matrix3 r = rotation_from_euler_zyx(angle(rng), angle(rng) / 2, angle(rng));
    const EulerZyx e = euler_zyx_from_rotation(r);
    EXPECT_TRUE(rotation_from_euler_zyx(e.anglez_rad, e.angley_rad, e.anglex_rad).isApprox(r, 1e-9));
  }
  for (double y : {kPi / 2, -kPi / 2}) {
    const Matrix3 r = rotation_from_euler_zyx(0.4, y, 0.25);
    const EulerZyx e = euler_zyx_from_rotation(r);
    EXPECT_DOUBLE_EQ(e.anglex_rad, 0.0);
    EXPECT_TRUE(rotation_from_euler_zyx(e.anglez_rad, e.angley_rad, e.anglex_rad).isApprox(r, 1e-9));
  }
}

}  // namespace
}  // namespace scancell::geometry
