#include "simulators/simulated_robot.h"

#include <gtest/gtest.h>

namespace scancell::simulators {
namespace {

using geometry::Isometry3;
using geometry::Vector3;

RobotOptions quiet_options() {
  RobotOptions options;
  options.repeatability_mm = 0.0;
  options.repeatability_deg = 0.0;
  options.clock_drift_ppm = 0.0;
  options.clock_offset_s = 100.0;
  return options;
}

Vector3 position(const geometry::AbbPose& pose) { return Vector3(pose.x_mm, pose.y_mm, pose.z_mm); }

TEST(SimulatedRobot, LinearMoveRunsAtTheCommandedSpeedWithRamps) {
  SimulatedRobot robot(quiet_options());
  const RobotSample start = robot.sample(0.0);
  Isometry3 target = geometry::isometry_from_abb_pose(start.pose);
  target.translation() += Vector3(0, 200, -100);
  const double length = std::hypot(200.0, 100.0);
  ASSERT_EQ(robot.start_linear(target, 100.0, 7, 0.0), abb_status::ok);
  EXPECT_EQ(robot.start_linear(target, 100.0, 8, 0.1), abb_status::busy);
  const double accel_s = 100.0 / robot.options().acceleration_mm_s2;
  const double expected_s = length / 100.0 + accel_s;
  ASSERT_TRUE(robot.motion_end_s(0.0).has_value());
  EXPECT_NEAR(*robot.motion_end_s(0.0), expected_s, 1e-9);
  // Mid-cruise speed from two samples 10 ms apart.
  const Vector3 a = position(robot.sample(1.0).pose), b = position(robot.sample(1.01).pose);
  EXPECT_NEAR((b - a).norm() / 0.01, 100.0, 1e-3);
  EXPECT_TRUE(drivers::RobotFlags::from_bits(robot.flags(1.0)).moving);
  EXPECT_FALSE(robot.take_motion_done(1.0).has_value());
  const auto done = robot.take_motion_done(expected_s + 0.001);
  ASSERT_TRUE(done.has_value());
  EXPECT_EQ(done->sequence, 7u);
  EXPECT_EQ(done->status, abb_status::ok);
  EXPECT_NEAR(done->controller_time_s, 100.0 + expected_s, 1e-9);
  EXPECT_LT((position(done->pose) - target.translation()).norm(), 1e-6);
  EXPECT_FALSE(robot.take_motion_done(expected_s + 0.002).has_value()) << "delivered once";
  const std::uint32_t flags = robot.flags(expected_s + 0.01);
  EXPECT_TRUE(drivers::RobotFlags::from_bits(flags).in_position);
  EXPECT_FALSE(drivers::RobotFlags::from_bits(flags).moving);
}

TEST(SimulatedRobot, StopEndsTheMoveWithMinusSeven) {
  SimulatedRobot robot(quiet_options());
  Isometry3 target = geometry::isometry_from_abb_pose(robot.sample(0).pose);
  target.translation() += Vector3(0, 300, 0);
  ASSERT_EQ(robot.start_linear(target, 100.0, 1, 0.0), abb_status::ok);
  EXPECT_TRUE(robot.stop(1.0));
  const auto done = robot.take_motion_done(2.0);
  ASSERT_TRUE(done.has_value());
  EXPECT_EQ(done->status, abb_status::stopped);
  EXPECT_EQ(robot.last_move_status(), abb_status::stopped);
  EXPECT_FALSE(drivers::RobotFlags::from_bits(robot.flags(2.0)).in_position);
}

TEST(SimulatedRobot, RefusesAnUnreachableTargetAndTooHighASpeed) {
  SimulatedRobot robot(quiet_options());
  Isometry3 target = geometry::isometry_from_abb_pose(robot.sample(0).pose);
  target.translation() = Vector3(2900, 0, 800);
  EXPECT_EQ(robot.start_linear(target, 100.0, 1, 0.0), abb_status::unreachable);
  target.translation() = Vector3(1200, 0, 1000);
  EXPECT_EQ(robot.start_linear(target, 1e5, 1, 0.0), abb_status::outside_limits);
  robot.refuse_next_move_unreachable();
  EXPECT_EQ(robot.start_linear(target, 100.0, 1, 0.0), abb_status::unreachable);
  EXPECT_EQ(robot.start_linear(target, 100.0, 1, 0.0), abb_status::ok);
}

TEST(SimulatedRobot, StraightPathBehindTheRobotEndsUnreachable) {
  SimulatedRobot robot(quiet_options());
  // Both ends are reachable (J1 = ±155°), but the straight line between them passes behind the robot
  // where J1 would need 180° (limit ±165°): accepted, then ends with −4 part way (abb-link.md).
  ASSERT_EQ(robot.start_joint({155, 0, 0, 0, 30, 0}, 100, 1, 0.0), abb_status::ok);
  ASSERT_TRUE(robot.take_motion_done(10.0).has_value());
  const Isometry3 target = robot.nominal_model().forward({-155, 0, 0, 0, 30, 0});
  ASSERT_EQ(robot.start_linear(target, 500.0, 3, 10.0), abb_status::ok);
  const auto done = robot.take_motion_done(100.0);
  ASSERT_TRUE(done.has_value());
  EXPECT_EQ(done->status, abb_status::unreachable);
  EXPECT_GT(done->pose.y_mm, 0.0) << "stopped on the +y side, before J1 ran out";
  EXPECT_EQ(robot.last_move_status(), abb_status::unreachable);
}

TEST(SimulatedRobot, MotorsOffRefusesMoves) {
  SimulatedRobot robot(quiet_options());
  robot.set_motors_on(false);
  EXPECT_EQ(robot.start_joint({0, 0, 0, 0, 0, 0}, 50, 1, 0.0), abb_status::motors_off);
  EXPECT_FALSE(drivers::RobotFlags::from_bits(robot.flags(0)).motors_on);
}

TEST(SimulatedRobot, JointMoveAndInjectedControllerError) {
  SimulatedRobot robot(quiet_options());
  EXPECT_EQ(robot.start_joint({10, 0, 0, 0, 30, 0}, 200, 1, 0.0), abb_status::ok) << "the server checks ≤ 100";
  ASSERT_TRUE(robot.take_motion_done(10.0).has_value());
  EXPECT_EQ(robot.start_joint({0, 0, 0, 0, 100, 0}, 50, 2, 10.0), abb_status::ok);
  // J5 leads: 70° at 180°/s with 600°/s² ramps.
  EXPECT_NEAR(*robot.motion_end_s(10.0) - 10.0, 70.0 / 180.0 + 180.0 / 600.0, 1e-9);
  ASSERT_TRUE(robot.take_motion_done(20.0).has_value());
  robot.fail_next_move(50050);
  EXPECT_EQ(robot.start_joint({0, 0, 0, 0, 30, 0}, 50, 3, 20.0), abb_status::ok);
  const auto failed = robot.take_motion_done(30.0);
  ASSERT_TRUE(failed.has_value());
  EXPECT_EQ(failed->status, abb_status::controller_error);
  EXPECT_EQ(failed->rapid_error, 50050);
  EXPECT_TRUE(drivers::RobotFlags::from_bits(robot.flags(30.0)).error);
  EXPECT_NEAR(failed->pose.z_mm, robot.nominal_model().forward({0, 0, 0, 0, 65, 0}).translation().z(), 1e-6);
}

TEST(SimulatedRobot, ReportedAndTruePoseDifferByTheRepeatability) {
  RobotOptions options = quiet_options();
  options.repeatability_mm = 0.02;
  options.seed = 11;
  SimulatedRobot robot(options);
  double sum_sq = 0;
  int count = 0;
  double t = 0;
  Isometry3 target = geometry::isometry_from_abb_pose(robot.sample(0).pose);
  for (int i = 0; i < 200; ++i) {
    target.translation().y() += (i % 2 == 0 ? 20.0 : -20.0);
    ASSERT_EQ(robot.start_linear(target, 500, i, t), abb_status::ok);
    t = *robot.motion_end_s(t) + 0.01;
    const auto reported = geometry::isometry_from_abb_pose(robot.sample(t).pose);
    const Vector3 error = robot.true_base_from_flange(t).translation() - reported.translation();
    sum_sq += error.squaredNorm();
    count += 3;
  }
  EXPECT_NEAR(std::sqrt(sum_sq / count), 0.02, 0.003);
}

TEST(SimulatedRobot, ControllerClockHasOffsetAndDrift) {
  RobotOptions options = quiet_options();
  options.clock_offset_s = 5000.0;
  options.clock_drift_ppm = 100.0;
  SimulatedRobot robot(options);
  EXPECT_DOUBLE_EQ(robot.controller_time_s(0.0), 5000.0);
  EXPECT_NEAR(robot.controller_time_s(1000.0), 5000.0 + 1000.1, 1e-9);
}

TEST(SimulatedRobot, StaticKinematicErrorMovesTheTruePose) {
  RobotOptions options = quiet_options();
  options.kinematic_error = true;
  options.dh_error[1][1] = 0.3;  // link 2 is 0.3 mm longer than the controller thinks
  SimulatedRobot robot(options);
  const auto reported = geometry::isometry_from_abb_pose(robot.sample(0).pose);
  const double error = (robot.true_base_from_flange(0).translation() - reported.translation()).norm();
  EXPECT_GT(error, 0.2);
  EXPECT_LT(error, 0.4);
}

TEST(SimulatedRobot, OptionsCheckNamesTheField) {
  RobotOptions options;
  options.max_speed_mm_s = 0;
  try {
    options.Check();
    FAIL();
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("max_speed_mm_s"), std::string::npos);
  }
}

}  // namespace
}  // namespace scancell::simulators
