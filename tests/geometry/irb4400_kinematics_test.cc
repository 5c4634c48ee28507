#include "geometry/irb4400_kinematics.h"

#include <gtest/gtest.h>

#include <random>

#include "geometry/abb_pose.h"

namespace scancell::geometry {
namespace {

TEST(Irb4400Kinematics, ForwardGivesTheValuesOfAbbLink) {
  const Irb4400Model model = Irb4400Model::nominal();
  const AbbPose zero = abb_pose_from_isometry(model.forward({0, 0, 0, 0, 0, 0}));
  EXPECT_NEAR(zero.x_mm, 1220, 1e-9);
  EXPECT_NEAR(zero.y_mm, 0, 1e-9);
  EXPECT_NEAR(zero.z_mm, 1720, 1e-9);
  EXPECT_NEAR(zero.q1, 0.7071, 1e-4);
  EXPECT_NEAR(zero.q3, 0.7071, 1e-4);
  const AbbPose j5 = abb_pose_from_isometry(model.forward({0, 0, 0, 0, 45, 0}));
  EXPECT_NEAR(j5.q1, 0.3827, 1e-4);
  EXPECT_NEAR(j5.q2, 0.0, 1e-9);
  EXPECT_NEAR(j5.q3, 0.9239, 1e-4);
  EXPECT_NEAR(j5.q4, 0.0, 1e-9);
}

TEST(Irb4400Kinematics, InverseReproducesRandomPosesWithinLimits) {
  const Irb4400Model model = Irb4400Model::nominal();
  std::mt19937_64 random(7);
  int checked = 0;
  for (int trial = 0; trial < 300; ++trial) {
    JointsDeg joints{};
    for (int i = 0; i < 6; ++i) {
      // Stay a little inside the limits and away from J4/J6 wrap-around ambiguity in the comparison.
      std::uniform_real_distribution<double> angle(model.limits[i].min_deg * 0.9, model.limits[i].max_deg * 0.9);
      joints[i] = angle(random);
    }
    joints[3] = std::clamp(joints[3], -170.0, 170.0);
    joints[5] = std::clamp(joints[5], -170.0, 170.0);
    if (std::abs(joints[4]) < 2.0) continue;  // wrist singularity: J4 and J6 not separately determined
    const auto pose = model.forward(joints);
    const auto solutions = model.inverse_all(pose);
    ASSERT_FALSE(solutions.empty());
    bool found = false;
    for (const auto& solution : solutions) {
      const auto error = difference(model.forward(solution), pose);
      EXPECT_LT(error.translation_mm, 1e-6);
      EXPECT_LT(error.rotation_rad, 1e-9);
      double distance = 0;
      for (int i = 0; i < 6; ++i) distance = std::max(distance, std::abs(solution[i] - joints[i]));
      found = found || distance < 1e-6;
    }
    EXPECT_TRUE(found) << "the original joints are among the solutions";
    const auto nearest = model.inverse_nearest(pose, joints);
    ASSERT_EQ(nearest.status, Irb4400Model::IkStatus::kOk);
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(nearest.joints_deg[i], joints[i], 1e-6);
    ++checked;
  }
  EXPECT_GT(checked, 250);
}

TEST(Irb4400Kinematics, FarTargetIsUnreachable) {
  const Irb4400Model model = Irb4400Model::nominal();
  auto pose = model.forward({0, 0, 0, 0, 30, 0});
  pose.translation() = Vector3(3000, 0, 1000);
  EXPECT_TRUE(model.inverse_all(pose).empty());
  EXPECT_EQ(model.inverse_nearest(pose, {}).status, Irb4400Model::IkStatus::kUnreachable);
}

TEST(Irb4400Kinematics, TargetOnlyReachableOutsideLimitsIsRefusedAsSuch) {
  const Irb4400Model model = Irb4400Model::nominal();
  // Behind the robot (J1 = 180°) is reachable by the geometry but J1 is limited to ±165°; the other shoulder
  // solution needs J2/J3 far outside their range.
  const auto pose = model.forward({180, 20, 10, 0, 30, 0});
  EXPECT_FALSE(model.inverse_all(pose).empty());
  EXPECT_EQ(model.inverse_nearest(pose, {}).status, Irb4400Model::IkStatus::kOutsideLimits);
}

TEST(Irb4400Kinematics, LimitCheckNamesTheJoint) {
  const Irb4400Model model = Irb4400Model::nominal();
  EXPECT_EQ(model.check_limits({0, 0, 0, 0, 0, 0}), "");
  EXPECT_NE(model.check_limits({0, 0, 70, 0, 0, 0}).find("J3"), std::string::npos);
  EXPECT_NE(model.check_limits({0, -71, 0, 0, 0, 0}).find("J2"), std::string::npos);
}

TEST(Irb4400LinearPath, ShortPathInFrontOfTheRobotIsFeasible) {
  const Irb4400Model model = Irb4400Model::nominal();
  const JointsDeg from{10, 20, 0, 0, 50, 0};
  Isometry3 to = model.forward(from);
  to.translation() += Vector3(100, -50, -80);
  const LinearPathPlan plan = plan_linear_path(model, from, to);
  ASSERT_TRUE(plan.feasible) << plan.failure;
  EXPECT_EQ(plan.feasible_fraction, 1.0);
  ASSERT_EQ(static_cast<int>(plan.path_joints_deg.size()), plan.point_count);
  EXPECT_LT(difference(model.forward(plan.path_joints_deg.back()), to).translation_mm, 1e-6);
}

TEST(Irb4400LinearPath, PathThroughTheWristSingularityFailsPartWay) {
  const Irb4400Model model = Irb4400Model::nominal();
  // J5 from +40° to −40° with J4 = 90°: the straight path passes J5 = 0, where J4 and J6 flip.
  const JointsDeg from{0, 10, 10, 90, 40, -90};
  const LinearPathPlan plan = plan_linear_path(model, from, model.forward(JointsDeg{0, 10, 10, 90, -40, -90}));
  EXPECT_FALSE(plan.feasible);
  EXPECT_GT(plan.feasible_fraction, 0.2);
  EXPECT_LT(plan.feasible_fraction, 0.8);
  EXPECT_NE(plan.failure.find("jumps"), std::string::npos) << plan.failure;
}

TEST(Irb4400LinearPath, TargetOutOfReachFailsWithAReason) {
  const Irb4400Model model = Irb4400Model::nominal();
  const JointsDeg from{0, 0, 0, 0, 30, 0};
  Isometry3 to = model.forward(from);
  to.translation() += Vector3(2000, 0, 0);
  const LinearPathPlan plan = plan_linear_path(model, from, to);
  EXPECT_FALSE(plan.feasible);
  EXPECT_NE(plan.failure.find("out of reach"), std::string::npos) << plan.failure;
}

}  // namespace
}  // namespace scancell::geometry
