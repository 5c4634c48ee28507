// The pictures the jobs write (issue 8): the numbers of the TCP and turntable reports recomputed from the
// job's data agree with the solvers' own RMS (so the residual model, its sign of rotation and its angle
// offsets are the solver's), the files are valid PNG in reports/, a picture that cannot be made is listed
// with its reason, and the frame sampler keeps a few evenly spaced frames and finds the one with the stripe.
#include "jobs/job_pictures.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <random>

#include "calib/sphere_pose_planner.h"
#include "calib/synthetic_sphere_scan.h"
#include "optics/opencv_camera_model.h"
#include "support/temp_directory.h"

namespace scancell::jobs {
namespace {

using geometry::Isometry3;
using geometry::Vector3;

double rms_of(const std::vector<double>& values) {
  double sum = 0.0;
  for (const double v : values) sum += v * v;
  return std::sqrt(sum / values.size());
}

// A camera for the residual map: the paper's focal length, looking along the scanner frame's +z.
calib::ScannerCalibration test_scanner() {
  calib::ScannerCalibration scanner;
  optics::PinholeIntrinsics k;
  k.fx_px = k.fy_px = 3293.0;
  k.cx_px = 640.0;
  k.cy_px = 512.0;
  Eigen::Isometry3d camera_from_scanner = Eigen::Isometry3d::Identity();
  camera_from_scanner.translation() = Vector3(0.0, 0.0, 132.0);
  scanner.camera = std::make_unique<optics::OpenCvCameraModel>(k, optics::OpenCvDistortion{}, camera_from_scanner,
                                                               optics::ImageSize{1280, 1024});
  return scanner;
}

bool is_png(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  char signature[8] = {};
  file.read(signature, 8);
  return file && std::string(signature, 8) == std::string("\x89PNG\r\n\x1a\n", 8);
}

TEST(JobPictures, TcpReportResidualsAreTheSolversAndItsSigmasItsCovariance) {
  std::mt19937_64 rng(12);
  const auto model = calib::SyntheticScannerModel::paper_like();
  const Isometry3 truth = calib::paper_flange_from_scanner();
  const Vector3 sphere(1250.0, 150.0, 450.0);
  const auto plan = calib::plan_tcp_poses(sphere, 15.38, truth, model);
  ASSERT_TRUE(plan.ok) << plan.message;
  const auto observations = calib::tcp_observations(
      calib::simulate_sphere_scan(model, truth, sphere, 15.38, plan.base_from_flange, {0.01, 0.02, 0.0}, 1, rng));
  calib::TcpCalibrationOptions options;
  options.sphere_radius_mm = 15.38;
  const auto report = calib::calibrate_tcp(observations, options);
  ASSERT_TRUE(report.flange_from_scanner);
  const auto data = tcp_report_data(7, observations, report, test_scanner());
  EXPECT_EQ(data.residuals.size(), report.num_points);
  EXPECT_NEAR(rms_of(data.residuals), report.rms_residual_mm, 1e-6 * report.rms_residual_mm);
  EXPECT_EQ(data.per_pose.size(), observations.size());
  ASSERT_EQ(data.parameters.size(), 7u);
  EXPECT_EQ(data.parameters[0].name, "X tx");
  EXPECT_NEAR(data.parameters[0].value, report.flange_from_scanner->translation().x(), 1e-9);
  EXPECT_NEAR(data.parameters[0].sigma, std::sqrt(report.covariance(3, 3)), 1e-12);
  EXPECT_FALSE(std::isfinite(data.parameters[6].sigma));  // the radius is fixed (certified), not estimated
}

TEST(JobPictures, TurntableReportResidualsAreTheJointFitsWithAndWithoutAngleOffsets) {
  for (const bool offsets : {false, true}) {
    std::mt19937_64 rng(13);
    const auto model = calib::SyntheticScannerModel::paper_like();
    calib::SyntheticTurntableScene scene;
    scene.base_from_table =
        calib::base_from_table_from_axis(Vector3(256.5, 1532.3, 694.3), Vector3(-0.0695, -0.1533, 0.9857).normalized());
    scene.sphere_centers_table_mm = {Vector3(80.0, 0.0, 20.0), Vector3(-35.0, 55.0, 121.2)};
    for (const double angle : {0.0, 90.0, 180.0, 270.0})
      scene.commanded_angles_rad.push_back(geometry::radians_from_degrees(angle));
    if (offsets) scene.angle_errors_rad = {0.0, 0.002, -0.0015, 0.001};
    const auto observations =
        calib::simulate_turntable_scan(model, calib::paper_flange_from_scanner(), scene, 12, {0.01, 0.0, 0.0}, rng);
    calib::TurntableCalibrationOptions options;
    options.sphere_radius_mm = scene.sphere_radius_mm;
    options.flange_from_scanner = calib::paper_flange_from_scanner();
    options.estimate_angle_offsets = offsets;
    const auto report = calib::calibrate_turntable_joint(observations, options);
    const auto data = turntable_report_data(9, observations, report, options, test_scanner());
    EXPECT_EQ(data.residuals.size(), report.num_points) << "offsets " << offsets;
    // The picture's residuals are the solver's: same rotation sense, same angle offsets.
    EXPECT_NEAR(rms_of(data.residuals), report.rms_residual_mm, 1e-3 * report.rms_residual_mm) << "offsets " << offsets;
    ASSERT_TRUE(report.uncertainty_estimated) << report.uncertainty_note;
    // The axis and its point, one row per angle offset, and the axis' two 1 sigma rows.
    EXPECT_EQ(data.parameters.size(), 6u + report.angle_offsets_deg.size() + 2u);
    EXPECT_EQ(data.parameters.back().name, "axis across");
    EXPECT_NEAR(data.parameters.back().sigma, report.axis_position_sigma_mm, 1e-12);
  }
}

TEST(JobPictures, PicturesAreWrittenToReportsAndAMissingFrameIsListedWithItsReason) {
  testing::TempDirectory directory;
  store::CellStore store(directory.path());
  std::mt19937_64 rng(14);
  const auto model = calib::SyntheticScannerModel::paper_like();
  const Isometry3 truth = calib::paper_flange_from_scanner();
  const Vector3 sphere(1250.0, 150.0, 450.0);
  const auto plan = calib::plan_tcp_poses(sphere, 15.38, truth, model);
  const auto observations = calib::tcp_observations(
      calib::simulate_sphere_scan(model, truth, sphere, 15.38, plan.base_from_flange, {0.01, 0.02, 0.0}, 1, rng));
  calib::TcpCalibrationOptions options;
  options.sphere_radius_mm = 15.38;
  const auto report = calib::calibrate_tcp(observations, options);
  const FrameSampler no_frames;
  const auto pictures = tcp_calibration_pictures(store, 21, observations, report, test_scanner(), no_frames, {});
  ASSERT_EQ(pictures.size(), 2u);
  EXPECT_EQ(pictures[0]["name"], "report");
  EXPECT_EQ(pictures[0]["path"], "reports/job-21-report.png");
  EXPECT_EQ(pictures[0]["width_px"], 1280);
  EXPECT_EQ(pictures[0]["crc32"].get<std::string>().size(), 8u);
  EXPECT_TRUE(is_png(directory.path() / "reports/job-21-report.png"));
  EXPECT_EQ(std::filesystem::file_size(directory.path() / "reports/job-21-report.png"),
            pictures[0]["bytes"].get<std::size_t>());
  EXPECT_EQ(pictures[1]["name"], "stripe");
  EXPECT_FALSE(pictures[1].contains("path"));
  EXPECT_EQ(pictures[1]["error"], "the job kept no camera frame");
  // A refused TCP calibration has no report, and says so instead of failing the job.
  calib::TcpCalibrationReport refused;
  const auto none = tcp_calibration_pictures(store, 22, observations, refused, test_scanner(), no_frames, {});
  EXPECT_EQ(none[0]["error"], "the TCP calibration has no result");
}

drivers::Frame frame_with_stripe(std::uint64_t index, bool stripe) {
  drivers::Frame frame;
  frame.frame_index = index;
  frame.width = 200;
  frame.height = 120;
  frame.pixels.assign(200 * 120, 10);
  if (stripe) {
    for (int v = 0; v < 120; ++v) {
      for (int u = 95; u <= 105; ++u) {
        frame.pixels[v * 200 + u] =
            static_cast<std::uint8_t>(10 + 200 * std::exp(-0.5 * std::pow((u - 100.0) / 1.5, 2)));
      }
    }
  }
  return frame;
}

TEST(JobPictures, FrameSamplerKeepsEvenlySpacedFramesAndFindsTheStripe) {
  FrameSampler sampler(4);
  for (std::uint64_t i = 0; i < 100; ++i) sampler.offer(frame_with_stripe(i, i == 64));
  EXPECT_LE(sampler.size(), 4u);
  EXPECT_GE(sampler.size(), 2u);
  const auto best = sampler.best_stripe({});
  ASSERT_TRUE(best);
  EXPECT_EQ(best->frame->frame_index, 64u);  // 64 is on every spacing the sampler uses (1, 2, …, 32, 64)
  EXPECT_GT(std::count_if(best->stripe.begin(), best->stripe.end(), [](const auto& p) { return p.valid; }), 100);
  sampler.clear();
  EXPECT_EQ(sampler.size(), 0u);
  EXPECT_FALSE(sampler.best_stripe({}));
}

}  // namespace
}  // namespace scancell::jobs
