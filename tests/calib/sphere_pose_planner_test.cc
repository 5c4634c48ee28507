#include "calib/sphere_pose_planner.h"

#include <gtest/gtest.h>

namespace scancell::calib {
namespace {

const Vector3 kSphere(1250.0, 150.0, 450.0);

TEST(SpherePosePlanner, DefaultPlanMeetsTheRulesAndIsObservable) {
  const auto scanner = SyntheticScannerModel::paper_like();
  const auto plan = plan_tcp_poses(kSphere, 15.38, paper_flange_from_scanner(), scanner);
  ASSERT_TRUE(plan.ok) << plan.message;
  EXPECT_EQ(plan.base_from_flange.size(), 40u);
  EXPECT_GE(plan.fewest_points_in_a_profile, 20u);
  EXPECT_GT(plan.observability.rotation_spread_deg, 90.0);
  EXPECT_GT(plan.observability.off_axis_rotation_deg, 10.0);
  EXPECT_LT(plan.observability.condition_number, 200.0);
  // Laser-plane offsets on both sides of the centre, between 0.3 r and 0.95 r.
  int near_side = 0, far_side = 0;
  for (const auto& pose : plan.base_from_flange) {
    const Vector3 centre = (pose * paper_flange_from_scanner()).inverse() * kSphere;
    const double offset = scanner.laser_plane_normal.dot(centre - scanner.laser_plane_point_mm) / 15.38;
    EXPECT_GE(std::abs(offset), 0.3 - 1e-9);
    EXPECT_LE(std::abs(offset), 0.95 + 1e-9);
    (offset > 0 ? far_side : near_side)++;
  }
  EXPECT_EQ(near_side, 20);
  EXPECT_EQ(far_side, 20);
}

TEST(SpherePosePlanner, DegeneratePlansAreRefusedBeforeTheRobotMoves) {
  const auto scanner = SyntheticScannerModel::paper_like();
  TcpPosePlanOptions yaw_only;
  yaw_only.min_tilt_deg = yaw_only.max_tilt_deg = 0.0;
  const auto single_axis = plan_tcp_poses(kSphere, 15.38, paper_flange_from_scanner(), scanner, yaw_only);
  EXPECT_FALSE(single_axis.ok);
  EXPECT_EQ(single_axis.observability.status, TcpStatus::kInsufficientRotation);
  TcpPosePlanOptions few;
  few.num_poses = 12;
  EXPECT_EQ(plan_tcp_poses(kSphere, 15.38, paper_flange_from_scanner(), scanner, few).observability.status,
            TcpStatus::kTooFewObservations);
  TcpPosePlanOptions bad;
  bad.max_offset_fraction = 1.2;
  EXPECT_THROW(plan_tcp_poses(kSphere, 15.38, paper_flange_from_scanner(), scanner, bad), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::calib
