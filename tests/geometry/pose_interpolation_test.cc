#include "geometry/pose_interpolation.h"

#include <gtest/gtest.h>

namespace scancell::geometry {
namespace {

TEST(PoseInterpolation, LinearPositionAndSlerpRotation) {
  const Isometry3 from = make_isometry(Matrix3::Identity(), Vector3(0, 0, 0));
  const Isometry3 to = make_isometry(Matrix3(Eigen::AngleAxisd(1.0, Vector3::UnitZ())), Vector3(100, 50, 0));
  const Isometry3 middle = interpolate_pose(from, to, 0.25);
  EXPECT_TRUE(middle.translation().isApprox(Vector3(25, 12.5, 0)));
  EXPECT_NEAR(Eigen::AngleAxisd(middle.linear()).angle(), 0.25, 1e-12);
  EXPECT_TRUE(interpolate_pose(from, to, 0.0).isApprox(from));
  EXPECT_TRUE(interpolate_pose(from, to, 1.0).isApprox(to));
}

TEST(PoseInterpolation, AtTimeFindsTheBracketingSamples) {
  std::vector<TimedPose> samples;
  for (int i = 0; i <= 10; ++i) {
    samples.push_back({0.004 * i, make_isometry(Matrix3(Eigen::AngleAxisd(0.01 * i, Vector3::UnitX())),
                                                Vector3(0.4 * i, 0, 0))});  // 100 mm/s at 250 Hz
  }
  const auto pose = interpolate_pose_at(samples, 0.0142, 0.01);
  ASSERT_TRUE(pose.has_value());
  EXPECT_NEAR(pose->translation().x(), 1.42, 1e-9);
  EXPECT_NEAR(Eigen::AngleAxisd(pose->linear()).angle(), 0.0355, 1e-9);
  EXPECT_FALSE(interpolate_pose_at(samples, -0.001, 0.01).has_value());
  EXPECT_FALSE(interpolate_pose_at(samples, 0.041, 0.01).has_value());
  EXPECT_TRUE(interpolate_pose_at(samples, 0.04, 0.01).has_value());
}

TEST(PoseInterpolation, RefusesToBridgeAGap) {
  std::vector<TimedPose> samples = {{0.0, Isometry3::Identity()}, {0.1, Isometry3::Identity()}};
  EXPECT_FALSE(interpolate_pose_at(samples, 0.05, 0.02).has_value());
  EXPECT_TRUE(interpolate_pose_at(samples, 0.05, 0.2).has_value());
}

}  // namespace
}  // namespace scancell::geometry
