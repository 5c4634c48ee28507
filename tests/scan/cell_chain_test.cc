// The chain of equation (15) against ground truth: views of an asymmetric object merged across table angles
// (this pins the angle's sign), the paper's merged-sphere figure, a ball bar, and a continuous pass with a
// camera-to-robot time offset. Every random test is seeded.
#include "scan/cell_chain.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "calib/sphere_pose_planner.h"
#include "calib/synthetic_sphere_scan.h"
#include "calib/turntable_calibration.h"
#include "geometry/abb_pose.h"
#include "scan/validation.h"

namespace scancell::scan {
namespace {

using geometry::radians_from_degrees;

constexpr double kRadiusMm = 15.38;
const calib::SphereScanNoise kNoise{0.01, 0.02, 0.0};

Isometry3 true_base_from_table() {
  return calib::base_from_table_from_axis(Vector3(256.478, 1532.271, 694.253), Vector3(-0.0695, -0.1533, 0.9857));
}

// The turntable calibrated the way a user would: a two-sphere fixture at 0/120/240°, the joint method.
CellCalibration calibrated_cell(std::mt19937_64& rng) {
  calib::SyntheticTurntableScene fixture;
  fixture.base_from_table = true_base_from_table();
  fixture.sphere_radius_mm = kRadiusMm;
  fixture.sphere_centers_table_mm = {Vector3(80.0, 0.0, 20.0), Vector3(-35.0, 55.0, 121.2)};
  fixture.commanded_angles_rad = {0.0, radians_from_degrees(120.0), radians_from_degrees(240.0)};
  const auto observations = calib::simulate_turntable_scan(calib::SyntheticScannerModel::paper_like(),
                                                           calib::paper_flange_from_scanner(), fixture, 9, kNoise, rng);
  calib::TurntableCalibrationOptions options;
  options.sphere_radius_mm = kRadiusMm;
  options.flange_from_scanner = calib::paper_flange_from_scanner();
  CellCalibration calibration;
  calibration.flange_from_scanner = calib::paper_flange_from_scanner();
  calibration.base_from_table = calib::calibrate_turntable_joint(observations, options).base_from_table;
  return calibration;
}

std::vector<RecordedProfile> stop_and_go_profiles(const std::vector<calib::TurntableObservation>& observations) {
  std::vector<RecordedProfile> profiles;
  for (const auto& observation : observations) {
    profiles.push_back(
        {0.0, observation.table_angle_rad, observation.base_from_flange, observation.points_scanner_mm, {}});
  }
  return profiles;
}

double rms_distance_to_sphere(const std::vector<Vector3>& points, const Vector3& centre, double radius) {
  double sum = 0.0;
  for (const auto& p : points) sum += std::pow((p - centre).norm() - radius, 2);
  return std::sqrt(sum / static_cast<double>(points.size()));
}

TEST(CellChain, OutputFramesAgree) {
  CellCalibration calibration;
  calibration.flange_from_scanner = calib::paper_flange_from_scanner();
  calibration.base_from_table = true_base_from_table();
  const Isometry3 base_from_flange =
      geometry::make_isometry(geometry::rotation_from_euler_zyx(0.3, -0.2, 2.9), Vector3(900.0, 1200.0, 1300.0));
  const double angle = radians_from_degrees(75.0);
  const Isometry3 in_base = output_from_scanner(calibration, base_from_flange, angle, OutputFrame::kBaseAtZero);
  const Isometry3 in_table = output_from_scanner(calibration, base_from_flange, angle, OutputFrame::kTable);
  EXPECT_LT((in_base.matrix() - (calibration.base_from_table * in_table).matrix()).norm(), 1e-9);
  // At θ = 0 the chain is the plain hand-eye chain.
  EXPECT_LT((output_from_scanner(calibration, base_from_flange, 0.0, OutputFrame::kBaseAtZero).matrix() -
             (base_from_flange * calibration.flange_from_scanner).matrix())
                .norm(),
            1e-9);
  EXPECT_EQ(output_frame_from_string("table"), OutputFrame::kTable);
  EXPECT_THROW(output_frame_from_string("world"), std::invalid_argument);
}

TEST(CellChain, ViewsOfAnAsymmetricObjectCoincide) {
  std::mt19937_64 rng(21);
  const CellCalibration calibration = calibrated_cell(rng);
  // Three spheres in an irregular triangle: no rotation about the axis maps the object onto itself.
  calib::SyntheticTurntableScene object;
  object.base_from_table = true_base_from_table();
  object.sphere_radius_mm = kRadiusMm;
  object.sphere_centers_table_mm = {Vector3(70.0, 10.0, 30.0), Vector3(-20.0, 60.0, 55.0), Vector3(-45.0, -50.0, 80.0)};
  for (double angle : {0.0, 90.0, 200.0, 310.0}) object.commanded_angles_rad.push_back(radians_from_degrees(angle));
  const auto observations = calib::simulate_turntable_scan(calib::SyntheticScannerModel::paper_like(),
                                                           calib::paper_flange_from_scanner(), object, 9, kNoise, rng);
  for (bool flip_sign : {false, true}) {
    double worst = 0.0;
    for (std::size_t j = 0; j < object.sphere_centers_table_mm.size(); ++j) {
      std::vector<calib::TurntableObservation> of_sphere;
      for (auto observation : observations) {
        if (observation.sphere != static_cast<int>(j)) continue;
        if (flip_sign) observation.table_angle_rad = -observation.table_angle_rad;
        of_sphere.push_back(observation);
      }
      const auto merged = reconstruct(stop_and_go_profiles(of_sphere), {}, calibration).points_mm;
      const Vector3 truth_at_zero = object.base_from_table * object.sphere_centers_table_mm[j];
      worst = std::max(worst, rms_distance_to_sphere(merged, truth_at_zero, kRadiusMm));
    }
    if (!flip_sign) {
      std::printf("asymmetric object, 4 views: worst per-sphere RMS distance to the true surface %.4f mm\n", worst);
      EXPECT_LT(worst, 0.04);  // the noise level: √(0.01² + 0.02²) ≈ 0.022 mm plus the axis error
    } else {
      EXPECT_GT(worst, 5.0);  // the opposite angle sign scatters the views by centimetres
    }
  }
}

TEST(CellChain, MergedSphereFigureAndBallBar) {
  std::mt19937_64 rng(22);
  const CellCalibration calibration = calibrated_cell(rng);
  // Paper 4.3: one sphere at 0°, 120°, 240°; and a 100 mm ball bar lying on the table.
  calib::SyntheticTurntableScene scene;
  scene.base_from_table = true_base_from_table();
  scene.sphere_radius_mm = kRadiusMm;
  const Vector3 first(40.0, -30.0, 40.0);
  const Vector3 second = first + 100.0 * Vector3(0.6, 0.8, 0.0);
  scene.sphere_centers_table_mm = {first, second};
  scene.commanded_angles_rad = {0.0, radians_from_degrees(120.0), radians_from_degrees(240.0)};
  const auto observations = calib::simulate_turntable_scan(calib::SyntheticScannerModel::paper_like(),
                                                           calib::paper_flange_from_scanner(), scene, 11, kNoise, rng);
  std::vector<calib::TurntableObservation> first_ball;
  for (const auto& observation : observations) {
    if (observation.sphere == 0) first_ball.push_back(observation);
  }
  const auto merged_sphere = reconstruct(stop_and_go_profiles(first_ball), {}, calibration).points_mm;
  const auto figure = validate_merged_sphere(merged_sphere, kRadiusMm);
  std::printf("merged sphere at 0/120/240: d_system %.4f mm, radius error %.4f mm, centre error %.4f mm\n",
              figure.d_system_mm, figure.radius_error_mm,
              (figure.fit.center_mm - scene.base_from_table * first).norm());
  EXPECT_LT(figure.d_system_mm, 0.04);
  EXPECT_LT(std::abs(figure.radius_error_mm), 0.03);
  EXPECT_LT((figure.fit.center_mm - scene.base_from_table * first).norm(), 0.03);

  const auto cloud = reconstruct(stop_and_go_profiles(observations), {}, calibration).points_mm;
  const auto bar =
      validate_ball_bar(cloud, scene.base_from_table * first, scene.base_from_table * second, kRadiusMm, 100.0);
  std::printf("ball bar 100 mm: length error %.4f mm\n", bar.length_error_mm);
  EXPECT_LT(std::abs(bar.length_error_mm), 0.03);
}

TEST(CellChain, ContinuousPassNeedsTheTimeOffset) {
  // A constant-speed linear pass over a sphere; the robot streams poses at 250 Hz, the camera runs free at
  // 100 Hz, and the camera's clock runs 15 ms ahead of the robot's.
  constexpr double kSpeedMmS = 40.0;
  constexpr double kTimeOffsetS = 0.015;
  const auto scanner = calib::SyntheticScannerModel::paper_like();
  const Isometry3 flange_from_scanner = calib::paper_flange_from_scanner();
  const Vector3 sphere_center(1100.0, -200.0, 350.0);
  const auto ends = calib::plan_sphere_sweep(sphere_center, kRadiusMm, flange_from_scanner, scanner, 2,
                                             geometry::Matrix3::Identity(), 0.95);
  const Vector3 path = ends[1].translation() - ends[0].translation();
  const double duration_s = path.norm() / kSpeedMmS;
  std::vector<geometry::TimedPose> stream;
  for (double t = -0.1; t <= duration_s + 0.1; t += 0.004) {
    Isometry3 pose = ends[0];
    pose.translation() += path.normalized() * kSpeedMmS * t;
    stream.push_back({t, pose});
  }
  std::mt19937_64 rng(23);
  std::vector<RecordedProfile> profiles;
  for (double camera_time = 0.0; camera_time <= duration_s; camera_time += 0.01) {
    // Where the flange really was at this frame: the robot-clock time is camera time − offset.
    const auto actual = geometry::interpolate_pose_at(stream, camera_time - kTimeOffsetS, 0.05);
    ASSERT_TRUE(actual.has_value());
    const Vector3 centre_scanner = (*actual * flange_from_scanner).inverse() * sphere_center;
    auto points = calib::sphere_profile(scanner, centre_scanner, kRadiusMm);
    calib::add_sensor_noise(scanner, 0.01, &points, rng);
    if (!points.empty()) profiles.push_back({camera_time, 0.0, std::nullopt, points, {}});
  }
  ASSERT_GT(profiles.size(), 40u);
  CellCalibration calibration;
  calibration.flange_from_scanner = flange_from_scanner;
  calibration.camera_to_robot_time_offset_s = kTimeOffsetS;
  const auto with_offset = reconstruct(profiles, stream, calibration);
  calibration.camera_to_robot_time_offset_s = 0.0;
  const auto without_offset = reconstruct(profiles, stream, calibration);
  ASSERT_TRUE(with_offset.skipped_profiles.empty());
  const double rms_with = rms_distance_to_sphere(with_offset.points_mm, sphere_center, kRadiusMm);
  const double rms_without = rms_distance_to_sphere(without_offset.points_mm, sphere_center, kRadiusMm);
  std::printf("continuous pass at %.0f mm/s, %.0f ms offset: RMS to the sphere %.4f mm with it, %.4f mm without\n",
              kSpeedMmS, 1e3 * kTimeOffsetS, rms_with, rms_without);
  EXPECT_LT(rms_with, 0.015);   // the sensor noise
  EXPECT_GT(rms_without, 0.1);  // 40 mm/s × 15 ms = 0.6 mm of shift along the path
}

TEST(CellChain, ProfilesWithoutAPoseAreSkippedAndBadInputRejected) {
  std::vector<geometry::TimedPose> stream = {{0.0, Isometry3::Identity()}, {1.0, Isometry3::Identity()}};
  std::vector<RecordedProfile> profiles = {{0.5, 0.0, std::nullopt, {Vector3(1, 2, 3)}, {}},
                                           {2.0, 0.0, std::nullopt, {Vector3(1, 2, 3)}, {}}};
  ReconstructionOptions options;
  options.max_pose_gap_s = 2.0;
  const auto report = reconstruct(profiles, stream, CellCalibration{}, options);
  EXPECT_EQ(report.profiles_used, 1u);
  ASSERT_EQ(report.skipped_profiles.size(), 1u);
  EXPECT_EQ(report.skipped_profiles[0], 1u);
  CellCalibration bad;
  bad.flange_from_scanner.linear() *= 2.0;
  EXPECT_THROW(reconstruct(profiles, stream, bad), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::scan
