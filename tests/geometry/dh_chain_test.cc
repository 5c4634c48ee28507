#include "geometry/dh_chain.h"

#include <gtest/gtest.h>

#include <array>

#include "geometry/abb_pose.h"

namespace scancell::geometry {
namespace {

// The IRB 4400/60 table of abb-link.md (d, a, α, θ offset).
std::array<DhLink, 6> irb4400_links() {
  const double deg = kPi / 180.0;
  return {DhLink{680, 200, -90 * deg, 0}, DhLink{0, 890, 0, -90 * deg}, DhLink{0, 150, -90 * deg, 0},
          DhLink{880, 0, 90 * deg, 0},    DhLink{0, 0, -90 * deg, 0},   DhLink{140, 0, 0, 180 * deg}};
}

// The controller's J3 is measured against the horizontal: serial θ3 = J3 − J2 (abb-link.md).
Isometry3 irb4400_flange(std::array<double, 6> controller_joints_deg) {
  std::array<double, 6> serial{};
  for (int i = 0; i < 6; ++i) serial[i] = radians_from_degrees(controller_joints_deg[i]);
  serial[2] = radians_from_degrees(controller_joints_deg[2] - controller_joints_deg[1]);
  const auto links = irb4400_links();
  return forward_kinematics(links, serial);
}

TEST(DhChain, Irb4400AtZeroJoints) {
  const AbbPose pose = abb_pose_from_isometry(irb4400_flange({0, 0, 0, 0, 0, 0}));
  EXPECT_NEAR(pose.x_mm, 1220, 1e-9);
  EXPECT_NEAR(pose.y_mm, 0, 1e-9);
  EXPECT_NEAR(pose.z_mm, 1720, 1e-9);
  EXPECT_NEAR(pose.q1, 0.7071, 1e-4);
  EXPECT_NEAR(pose.q2, 0.0, 1e-9);
  EXPECT_NEAR(pose.q3, 0.7071, 1e-4);
  EXPECT_NEAR(pose.q4, 0.0, 1e-9);
}

TEST(DhChain, Irb4400WithJ5At45Degrees) {
  const AbbPose pose = abb_pose_from_isometry(irb4400_flange({0, 0, 0, 0, 45, 0}));
  EXPECT_NEAR(pose.q1, 0.3827, 1e-4);
  EXPECT_NEAR(pose.q2, 0.0, 1e-9);
  EXPECT_NEAR(pose.q3, 0.9239, 1e-4);
  EXPECT_NEAR(pose.q4, 0.0, 1e-9);
}

TEST(DhChain, RefusesAWrongJointCount) {
  const auto links = irb4400_links();
  const std::array<double, 5> joints{};
  EXPECT_THROW(forward_kinematics(links, joints), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::geometry
