#include "scan/scan_planner.h"

#include <gtest/gtest.h>

#include "optics/reference_scanner.h"

namespace scancell::scan {
namespace {

// A flange_from_scanner like the paper's section 4.2 (rotation only roughly, translation as printed).
Isometry3 paper_like_flange_from_scanner() {
  geometry::Matrix3 r;
  r << -0.0070, -0.9998, 0.0030, 0.1476, -0.0040, -0.9890, 0.9890, -0.0064, 0.1477;
  return geometry::make_isometry(geometry::nearest_rotation(r), Vector3(527.215, 11.762, 420.643));
}

MeasuringField reference_field() {
  const auto camera = optics::reference_opencv_camera();
  return measuring_field(camera, optics::reference_laser_plane(), 24.0);
}

TEST(MeasuringField, OfThePaperScannerLiesInThePlaneAtTheStandOff) {
  const auto camera = optics::reference_opencv_camera();
  const auto plane = optics::reference_laser_plane();
  const MeasuringField field = measuring_field(camera, plane, 24.0);
  EXPECT_NEAR(plane.signed_distance_mm(field.center_mm), 0.0, 1e-9);
  EXPECT_NEAR(field.width_direction.dot(plane.normal), 0.0, 1e-9);
  EXPECT_NEAR(field.depth_direction.dot(plane.normal), 0.0, 1e-9);
  // 1024 rows at fy ≈ 3291 px seen from ~132 mm: a line of about 41 mm, as the paper's field.
  EXPECT_GT(field.width_mm, 30.0);
  EXPECT_LT(field.width_mm, 55.0);
  const double stand_off_mm = (camera.camera_centre_scanner_mm() - field.center_mm).norm();
  EXPECT_NEAR(stand_off_mm, 132.0, 15.0);
  EXPECT_GT(field.depth_direction.dot(camera.camera_centre_scanner_mm() - field.center_mm), 0.0);
}

TEST(ScanPlanner, PassesPutTheFieldCentreOverTheBoxAndSweepAcrossIt) {
  ScanPlanOptions options;
  options.box_min_table_mm = Vector3(-60, -60, 0);
  options.box_max_table_mm = Vector3(60, 60, 30);
  options.table_angles_deg = {0.0};
  options.scanner_yaws_deg = {0.0};  // the line along base x
  const Isometry3 base_from_table = geometry::make_isometry(geometry::Matrix3::Identity(), Vector3(1200, 0, 600));
  const Isometry3 flange_from_scanner = paper_like_flange_from_scanner();
  const MeasuringField field = reference_field();
  const ScanPlan plan = plan_scan(options, field, base_from_table, flange_from_scanner);
  ASSERT_FALSE(plan.passes.empty());
  EXPECT_DOUBLE_EQ(plan.kept_length_fraction, 1.0);
  // 120 mm across at ~41 mm × 0.75 per pass: 4 passes in one layer (30 mm deep within a 24 mm DOF needs 2).
  EXPECT_EQ(plan.passes.size(), 4u * 2u);
  for (const ScanPass& pass : plan.passes) {
    const Vector3 start = (pass.start_base_from_flange * flange_from_scanner) * field.center_mm;
    const Vector3 end = (pass.end_base_from_flange * flange_from_scanner) * field.center_mm;
    // The sweep runs along base y over the box plus run-in, at constant x and z.
    EXPECT_NEAR(start.x(), end.x(), 1e-6);
    EXPECT_NEAR(start.z(), end.z(), 1e-6);
    EXPECT_NEAR(std::abs(end.y() - start.y()), 120.0 + 2 * options.run_in_mm, 1e-6);
    EXPECT_GT(start.x(), 1200 - 60);
    EXPECT_LT(start.x(), 1200 + 60);
    // The camera looks down: the field's depth direction (towards the camera) is base +z.
    const Vector3 depth_base = (pass.start_base_from_flange * flange_from_scanner).linear() * field.depth_direction;
    EXPECT_NEAR(depth_base.z(), 1.0, 1e-9);
    // Both passes' orientation is the same along the pass (a pure translation).
    EXPECT_TRUE(pass.start_base_from_flange.linear().isApprox(pass.end_base_from_flange.linear()));
  }
}

TEST(ScanPlanner, AnObjectBeyondReachIsTrimmedAndOtherAnglesBringItBack) {
  // A 1500 × 300 mm mould whose far end is out of reach at 0°: from 180° the other end comes near.
  ScanPlanOptions options;
  options.box_min_table_mm = Vector3(-750, -150, 0);
  options.box_max_table_mm = Vector3(750, 150, 60);
  options.table_angles_deg = {0.0};
  options.scanner_yaws_deg = {0.0};
  const Isometry3 base_from_table = geometry::make_isometry(geometry::Matrix3::Identity(), Vector3(1300, 0, 500));
  {
    // Where the flange would be over the near and the far end of the mould (the scanner sits ~680 mm
    // from the flange, so this is not the mould's own distance).
    options.reach_mm = 1e5;
    const ScanPlan unlimited = plan_scan(options, reference_field(), base_from_table, paper_like_flange_from_scanner());
    double nearest = 1e9, farthest = 0;
    for (const ScanPass& pass : unlimited.passes) {
      for (const auto* pose : {&pass.start_base_from_flange, &pass.end_base_from_flange}) {
        nearest = std::min(nearest, pose->translation().norm());
        farthest = std::max(farthest, pose->translation().norm());
      }
    }
    options.reach_mm = 0.5 * (nearest + farthest);
  }
  const ScanPlan one = plan_scan(options, reference_field(), base_from_table, paper_like_flange_from_scanner());
  EXPECT_LT(one.kept_length_fraction, 0.9);
  EXPECT_FALSE(one.notes.empty());
  for (const ScanPass& pass : one.passes) {
    EXPECT_LE(pass.start_base_from_flange.translation().norm(), options.reach_mm + 1e-6);
    EXPECT_LE(pass.end_base_from_flange.translation().norm(), options.reach_mm + 1e-6);
  }
  options.table_angles_deg = {0.0, 90.0, 180.0, 270.0};
  const ScanPlan four = plan_scan(options, reference_field(), base_from_table, paper_like_flange_from_scanner());
  EXPECT_GT(four.passes.size(), one.passes.size());
}

TEST(ScanPlanner, WithoutAYawTheLineRunsAcrossTheLongerSideAtEachAngle) {
  ScanPlanOptions options;
  options.box_min_table_mm = Vector3(-200, -40, 0);
  options.box_max_table_mm = Vector3(200, 40, 10);
  options.table_angles_deg = {0.0, 90.0};
  const Isometry3 base_from_table = geometry::make_isometry(geometry::Matrix3::Identity(), Vector3(1200, 0, 600));
  const Isometry3 flange_from_scanner = paper_like_flange_from_scanner();
  const MeasuringField field = reference_field();
  const ScanPlan plan = plan_scan(options, field, base_from_table, flange_from_scanner);
  // 80 mm across at ~31 mm per pass: 3 passes per angle (one layer), each sweeping the 400 mm side.
  ASSERT_EQ(plan.passes.size(), 6u);
  for (const ScanPass& pass : plan.passes) {
    const Vector3 sweep = (pass.end_base_from_flange.translation() - pass.start_base_from_flange.translation());
    const Vector3 long_side =
        geometry::rotation_about_z(geometry::radians_from_degrees(pass.table_angle_deg)).linear() * Vector3::UnitX();
    EXPECT_NEAR(std::abs(sweep.normalized().dot(long_side)), 1.0, 1e-9) << pass.label;
    EXPECT_NEAR(sweep.norm(), 400.0 + 2 * options.run_in_mm, 1e-6);
  }
}

TEST(ScanPlanner, WithTheArmsKinematicsEveryPassCanBeDrivenStraightFromItsStartJoints) {
  // The mould of the reference cell, far enough out that the kinematics cut passes the reach sphere keeps.
  ScanPlanOptions options;
  options.box_min_table_mm = Vector3(-750, -300, 100);
  options.box_max_table_mm = Vector3(750, 0, 160);
  options.table_angles_deg = {0.0, 120.0, 240.0};
  const geometry::Irb4400Model model = geometry::Irb4400Model::nominal();
  options.kinematics = &model;
  const Isometry3 base_from_table = geometry::make_isometry(geometry::Matrix3::Identity(), Vector3(1400, 800, 400));
  const ScanPlan plan = plan_scan(options, reference_field(), base_from_table, paper_like_flange_from_scanner());
  ASSERT_FALSE(plan.passes.empty());
  options.kinematics = nullptr;
  const ScanPlan by_reach = plan_scan(options, reference_field(), base_from_table, paper_like_flange_from_scanner());
  EXPECT_LE(plan.kept_length_fraction, by_reach.kept_length_fraction + 1e-9);
  for (const ScanPass& pass : plan.passes) {
    ASSERT_TRUE(pass.start_joints_deg.has_value()) << pass.label;
    EXPECT_TRUE(model.check_limits(*pass.start_joints_deg).empty());
    EXPECT_LT(geometry::difference(model.forward(*pass.start_joints_deg), pass.start_base_from_flange).translation_mm,
              1e-6);
    const auto path = geometry::plan_linear_path(model, *pass.start_joints_deg, pass.end_base_from_flange);
    EXPECT_TRUE(path.feasible) << pass.label << ": " << path.failure;
  }
}

TEST(ScanPlanner, RefusesBadOptions) {
  ScanPlanOptions options;
  options.overlap = 0.95;
  EXPECT_THROW(plan_scan(options, reference_field(), Isometry3::Identity(), Isometry3::Identity()),
               std::invalid_argument);
  options = {};
  options.scanner_yaws_deg = {0.0, 90.0};  // three angles by default
  EXPECT_THROW(plan_scan(options, reference_field(), Isometry3::Identity(), Isometry3::Identity()),
               std::invalid_argument);
  options = {};
  options.table_angles_deg.clear();
  EXPECT_THROW(plan_scan(options, reference_field(), Isometry3::Identity(), Isometry3::Identity()),
               std::invalid_argument);
}

}  // namespace
}  // namespace scancell::scan
