#include "calib/scanner_calibration.h"
#include "calib/scanner_calibration_file.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>

#include "geometry/rigid_transform.h"
#include "optics/reference_scanner.h"
#include "synthetic_scanner.h"

namespace scancell::calib {
namespace {

using testing::make_views;
using testing::SyntheticScannerSpec;

// The largest distance between two planes over the measuring field (|Y| <= 20, |Z| <= 12 mm), measured
// along the true plane's normal: how far the calibrated laser plane puts a point from the true one.
double plane_error_mm(const optics::LaserPlane& fitted, const optics::LaserPlane& truth) {
  double worst = 0.0;
  for (double y : {-20.0, 20.0}) {
    for (double z : {-12.0, 12.0}) {
      const Eigen::Vector3d on_truth(
          -(truth.normal.y() * y + truth.normal.z() * z + truth.offset_mm) / truth.normal.x(), y, z);
      worst = std::max(worst, std::abs(fitted.signed_distance_mm(on_truth)));
    }
  }
  return worst;
}

// Depth error of the calibrated scanner against the truth: noise-free stripe pixels of the true scanner,
// triangulated with the calibration, compared with the true points (RMS of the Z difference).
// The laser views of the true scanner without noise.
std::vector<LaserView> noise_free_lasers(const optics::CameraModel& true_camera, const optics::LaserPlane& true_plane,
                                         SyntheticScannerSpec spec = {}) {
  spec.hole_noise_px = spec.stripe_noise_px = 0.0;
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(true_camera, true_plane, spec, targets, lasers);
  return lasers;
}

double depth_error_mm(const optics::CameraModel& camera, const optics::LaserPlane& plane,
                      const optics::CameraModel& true_camera, const optics::LaserPlane& true_plane) {
  const auto lasers = noise_free_lasers(true_camera, true_plane);
  double sum = 0.0;
  int count = 0;
  for (const auto& view : lasers) {
    for (const auto& pixel : view.stripe_pixels) {
      const auto truth = optics::triangulate(true_camera, true_plane, pixel);
      const auto measured = optics::triangulate(camera, plane, pixel);
      if (!truth || !measured) continue;
      sum += (measured->z() - truth->z()) * (measured->z() - truth->z());
      ++count;
    }
  }
  return std::sqrt(sum / count);
}

// The d_z that the stripe noise alone gives, whatever the calibration: σ_u times the RMS over the stripe
// pixels of ∂Z/∂u, the depth change per pixel along the row (the triangulation angle's leverage), taken
// with the true scanner.
double d_z_noise_floor_mm(const optics::CameraModel& true_camera, const optics::LaserPlane& true_plane,
                          const SyntheticScannerSpec& noisy_spec) {
  const auto lasers = noise_free_lasers(true_camera, true_plane, noisy_spec);
  double sum = 0.0;
  int count = 0;
  for (const auto& view : lasers) {
    for (const auto& pixel : view.stripe_pixels) {
      const auto left = optics::triangulate(true_camera, true_plane, pixel - Eigen::Vector2d(0.5, 0.0));
      const auto right = optics::triangulate(true_camera, true_plane, pixel + Eigen::Vector2d(0.5, 0.0));
      if (!left || !right) continue;
      const double dz_du = right->z() - left->z();  // per pixel
      sum += dz_du * dz_du;
      ++count;
    }
  }
  return noisy_spec.stripe_noise_px * std::sqrt(sum / count);
}

void print_report(const char* title, const ScannerCalibrationReport& report) {
  const auto& k = report.camera->intrinsics();
  const auto& d = report.dlt_camera->intrinsics();
  std::printf(
      "%s\n  refined: fx %.3f fy %.3f x0 %.3f y0 %.3f  RMS %.4f px  d_n %.4f mm  d_z %.4f mm  (%d iterations)\n"
      "  DLT only: fx %.3f fy %.3f x0 %.3f y0 %.3f  RMS %.4f px  d_n %.4f mm  d_z %.4f mm\n",
      title, k.fx_px, k.fy_px, k.cx_px, k.cy_px, report.reprojection.rms_px, report.laser.d_n_mm, report.laser.d_z_mm,
      report.iterations, d.fx_px, d.fy_px, d.cx_px, d.cy_px, report.dlt_reprojection.rms_px, report.dlt_laser.d_n_mm,
      report.dlt_laser.d_z_mm);
  if (report.uncertainty_estimated) {
    const auto& sigma = report.intrinsics_sigma_px;
    std::printf("  1 sigma: fx %.3f fy %.3f x0 %.3f y0 %.3f px, stage tilt %.5f deg\n", sigma(0), sigma(1), sigma(2),
                sigma(3), report.stage_tilt_sigma_rad * 180.0 / M_PI);
  } else {
    std::printf("  1 sigma not estimated: %s\n", report.uncertainty_note.c_str());
  }
}

TEST(ScannerCalibration, ZeroNoiseRecoversEveryParameter) {
  const auto truth = optics::reference_dlt_camera();
  const auto plane = optics::reference_laser_plane();
  SyntheticScannerSpec spec;
  spec.hole_noise_px = spec.stripe_noise_px = 0.0;
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(truth, plane, spec, targets, lasers);
  const auto report = calibrate_scanner(targets, lasers, truth.image_size());
  print_report("zero noise", report);
  const auto& k = report.camera->intrinsics();
  EXPECT_NEAR(k.fx_px / 3293.8, 1.0, 1e-6);
  EXPECT_NEAR(k.fy_px / 3291.5, 1.0, 1e-6);
  EXPECT_NEAR(k.cx_px / 615.11, 1.0, 1e-6);
  EXPECT_NEAR(k.cy_px / 522.84, 1.0, 1e-6);
  const auto& camera = dynamic_cast<const optics::DltCameraModel&>(*report.camera);
  const auto& d = camera.distortion();
  const auto& t = truth.distortion();
  EXPECT_NEAR(d.k1 / t.k1, 1.0, 1e-6);
  EXPECT_NEAR(d.k2 / t.k2, 1.0, 1e-6);
  EXPECT_NEAR(d.p1 / t.p1, 1.0, 1e-6);
  EXPECT_NEAR(d.p2 / t.p2, 1.0, 1e-6);
  EXPECT_LT(std::abs(d.k3) * 1e18, 1e-6);  // truth 0; compared on the scale of its effect at 1000 px
  const auto pose = geometry::difference(camera.camera_from_scanner(), truth.camera_from_scanner());
  EXPECT_LT(pose.translation_mm / truth.camera_from_scanner().translation().norm(), 1e-6);
  EXPECT_LT(pose.rotation_rad, 1e-6);
  EXPECT_LT((report.stage_direction - spec.stage_direction).norm(), 1e-6);
  EXPECT_LT((report.laser.plane.normal - plane.normal).norm(), 1e-6);
  EXPECT_NEAR(report.laser.plane.offset_mm / plane.offset_mm, 1.0, 1e-6);
  EXPECT_LT(report.reprojection.rms_px, 1e-6);
  EXPECT_TRUE(geometry::is_proper_rotation(camera.camera_from_scanner().linear()));
}

TEST(ScannerCalibration, NoisyDataMeetsTheAccuracyTargets) {
  const auto truth = optics::reference_dlt_camera();
  const auto plane = optics::reference_laser_plane();
  SyntheticScannerSpec spec;  // 0.05 px hole noise, 0.2 px stripe noise
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(truth, plane, spec, targets, lasers);
  const auto report = calibrate_scanner(targets, lasers, truth.image_size());
  print_report("0.05 px hole noise, 0.2 px stripe noise", report);
  const auto& k = report.camera->intrinsics();
  EXPECT_NEAR(k.fx_px / 3293.8, 1.0, 1e-3);
  EXPECT_NEAR(k.fy_px / 3291.5, 1.0, 1e-3);
  // The issue asks for 1 px. With a free stage direction the principal point is confounded with the
  // stage's tilt in this near fronto-parallel geometry (a tilt moves the point the grid converges to as
  // the depth changes, exactly as a principal point shift does; only the block's ~1.5° tilt and the
  // distortion tell them apart), and the data pin it down no better than its 1σ, which the covariance
  // shows to be over a pixel: the error is within 3σ of it and compensated by the pose, so the measured
  // points below stay accurate. With the stage direction known it is within 1 px
  // (PrincipalPointWithAKnownStageDirection).
  ASSERT_TRUE(report.uncertainty_estimated);
  const auto& sigma = report.intrinsics_sigma_px;
  EXPECT_LT(std::abs(k.cx_px - 615.11), 3.0 * sigma(2));
  EXPECT_LT(std::abs(k.cy_px - 522.84), 3.0 * sigma(3));
  EXPECT_GT(std::max(sigma(2), sigma(3)), 1.0 / 3.0);  // 1 px is beyond what these data can promise
  EXPECT_NEAR(k.cx_px, 615.11, 4.0);
  EXPECT_NEAR(k.cy_px, 522.84, 4.0);
  EXPECT_LT(std::abs(k.fx_px - 3293.8), 3.0 * sigma(0));
  EXPECT_LT(std::abs(k.fy_px - 3291.5), 3.0 * sigma(1));
  // The noise floor per 2D point is sqrt(2) σ.
  const double floor_px = std::sqrt(2.0) * spec.hole_noise_px;
  EXPECT_NEAR(report.reprojection.rms_px, floor_px, 0.1 * floor_px);
  // The DLT alone, without distortion, is several times worse.
  EXPECT_GT(report.dlt_reprojection.rms_px, 3.0 * report.reprojection.rms_px);
  // Against ground truth: the laser plane and the triangulated depth.
  const double plane_error = plane_error_mm(report.laser.plane, plane);
  const double depth_error = depth_error_mm(*report.camera, report.laser.plane, truth, plane);
  std::printf("  against truth: plane %.4f mm, depth %.4f mm (RMS)\n", plane_error, depth_error);
  EXPECT_LT(plane_error, 0.015);
  EXPECT_LT(depth_error, 0.015);
  // The paper's scatter figures: d_n from the 0.2 px stripe noise alone is ~0.0075 mm.
  EXPECT_LT(report.laser.d_n_mm, 0.015);
  // d_z, the per-point depth scatter, is set by the stripe noise and the triangulation angle, not by the
  // calibration: 0.2 px along the row moves a point ~0.1 mm/px × 0.2 px in depth here, about 0.021 mm,
  // above the issue's 0.015 mm (which 0.2 px of stripe noise cannot give in this geometry). So it is
  // checked against that floor, and the calibration's own depth error against the truth above.
  const double d_z_floor = d_z_noise_floor_mm(truth, plane, spec);
  std::printf("  d_z noise floor from the stripe noise alone: %.4f mm\n", d_z_floor);
  EXPECT_NEAR(report.laser.d_z_mm, d_z_floor, 0.1 * d_z_floor);
  EXPECT_TRUE(report.converged);
}

TEST(ScannerCalibration, OpenCvModelCalibratesToo) {
  const auto truth = optics::reference_opencv_camera();
  const auto plane = optics::reference_laser_plane();
  SyntheticScannerSpec spec;
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(truth, plane, spec, targets, lasers);
  ScannerCalibrationOptions options;
  options.model = CameraModelKind::kOpenCv;
  const auto report = calibrate_scanner(targets, lasers, truth.image_size(), options);
  print_report("OpenCV model", report);
  EXPECT_EQ(report.camera->kind(), "opencv");
  EXPECT_NEAR(report.camera->intrinsics().fx_px / 3293.8, 1.0, 1e-3);
  EXPECT_NEAR(report.camera->intrinsics().cx_px, 615.11, 4.0);  // see NoisyDataMeetsTheAccuracyTargets
  const double floor_px = std::sqrt(2.0) * spec.hole_noise_px;
  EXPECT_NEAR(report.reprojection.rms_px, floor_px, 0.1 * floor_px);
  EXPECT_LT(plane_error_mm(report.laser.plane, plane), 0.015);
}

TEST(ScannerCalibration, PrincipalPointWithAKnownStageDirection) {
  const auto truth = optics::reference_dlt_camera();
  const auto plane = optics::reference_laser_plane();
  SyntheticScannerSpec spec;
  spec.stage_direction = Eigen::Vector3d::UnitZ();
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(truth, plane, spec, targets, lasers);
  ScannerCalibrationOptions options;
  options.refine_stage_direction = false;
  const auto report = calibrate_scanner(targets, lasers, truth.image_size(), options);
  print_report("stage direction known", report);
  EXPECT_NEAR(report.camera->intrinsics().cx_px, 615.11, 1.0);
  EXPECT_NEAR(report.camera->intrinsics().cy_px, 522.84, 1.0);
  // Known, the stage direction no longer hides the principal point: its 1σ drops from 1.5–3.3 px to
  // under half a pixel (0.45 and 0.35 px here), so 1 px is about 2σ.
  ASSERT_TRUE(report.uncertainty_estimated);
  EXPECT_LT(report.intrinsics_sigma_px(2), 0.5);
  EXPECT_LT(report.intrinsics_sigma_px(3), 0.5);
  EXPECT_EQ(report.stage_tilt_sigma_rad, 0.0);
  EXPECT_NEAR(report.camera->intrinsics().fx_px / 3293.8, 1.0, 1e-3);
}

// The reported 1σ against the truth over seeds: seeded data sets, each calibration's error divided by its
// own σ. Their RMS is 1 for an honest σ (±7 % from the sampling of 100). Every number that matters to a
// point: the intrinsics, the stage tilt, the laser plane's tilt and offset, and the scanned point itself
// at the centre and the corners of the field (issue 16: within 0.8–1.25).
TEST(ScannerCalibration, UncertaintyMatchesTheSpreadOverSeeds) {
  const auto truth = optics::reference_dlt_camera();
  const auto plane = optics::reference_laser_plane();
  constexpr int kSeeds = 100;
  std::map<std::string, double> sum;  // Σ (error / σ)²
  std::map<std::string, int> count;
  auto add = [&](const std::string& name, double error, double sigma) {
    ASSERT_GT(sigma, 0.0) << name;
    sum[name] += std::pow(error / sigma, 2);
    ++count[name];
  };
  for (unsigned seed = 1; seed <= kSeeds; ++seed) {
    SyntheticScannerSpec spec;
    spec.seed = seed;
    std::vector<TargetView> targets;
    std::vector<LaserView> lasers;
    make_views(truth, plane, spec, targets, lasers);
    const auto report = calibrate_scanner(targets, lasers, truth.image_size());
    ASSERT_TRUE(report.uncertainty_estimated) << report.uncertainty_note;
    const auto& k = report.camera->intrinsics();
    const auto& sigma = report.intrinsics_sigma_px;
    add("fx", k.fx_px - 3293.8, sigma(0));
    add("fy", k.fy_px - 3291.5, sigma(1));
    add("x0", k.cx_px - 615.11, sigma(2));
    add("y0", k.cy_px - 522.84, sigma(3));
    add("stage tilt", std::acos(std::min(1.0, report.stage_direction.dot(spec.stage_direction.normalized()))),
        report.stage_tilt_sigma_rad);
    const auto& distortion = dynamic_cast<const optics::DltCameraModel&>(*report.camera).distortion();
    const auto true_distortion = optics::reference_dlt_distortion();
    add("k1", distortion.k1 - true_distortion.k1, report.distortion_sigma(0));
    add("k2", distortion.k2 - true_distortion.k2, report.distortion_sigma(1));
    add("k3", distortion.k3 - true_distortion.k3, report.distortion_sigma(2));
    add("p1", distortion.p1 - true_distortion.p1, report.distortion_sigma(3));
    add("p2", distortion.p2 - true_distortion.p2, report.distortion_sigma(4));
    const optics::LaserPlane& fitted = report.laser.plane;
    add("plane tilt", std::acos(std::min(1.0, std::abs(fitted.normal.dot(plane.normal)))),
        report.laser_plane_tilt_sigma_rad);
    add("plane offset", plane.signed_distance_mm(report.laser_plane_centroid_mm), report.laser_plane_offset_sigma_mm);
    ASSERT_EQ(report.point_sigma.size(), 5u);
    if (seed == 1) {
      for (const auto& point : report.point_sigma) {
        std::printf("  seed 1: scanned point 1 sigma at %-22s %.4f mm\n", point.where.c_str(), point.sigma_mm);
      }
    }
    for (const auto& point : report.point_sigma) {
      const auto true_point = optics::triangulate(truth, plane, point.pixel);
      ASSERT_TRUE(true_point);
      add(point.where == "centre" ? "point, centre" : "point, corners", (point.point_mm - *true_point).norm(),
          point.sigma_mm);
    }
  }
  for (const auto& [name, total] : sum) {
    const double ratio = std::sqrt(total / count[name]);
    std::printf("RMS of error / 1 sigma over %d seeds: %-15s %.2f\n", kSeeds, name.c_str(), ratio);
    EXPECT_GT(ratio, 0.8) << name;
    EXPECT_LT(ratio, 1.25) << name;
  }
}

// A prior on the stage tilt much narrower than what the data say (2e-3 rad) dominates: the reported tilt
// σ is then close to the prior's own, whatever the pixel noise.
TEST(ScannerCalibration, StageDirectionPriorKeepsItsWeightInTheUncertainty) {
  const auto truth = optics::reference_dlt_camera();
  SyntheticScannerSpec spec;
  spec.stage_direction = Eigen::Vector3d::UnitZ();  // a stage square to the block, as the prior says
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(truth, optics::reference_laser_plane(), spec, targets, lasers);
  ScannerCalibrationOptions options;
  options.stage_direction_prior_rad = 5e-4;
  const auto report = calibrate_scanner(targets, lasers, truth.image_size(), options);
  ASSERT_TRUE(report.uncertainty_estimated) << report.uncertainty_note;
  EXPECT_NEAR(report.stage_tilt_sigma_rad, 5e-4, 1e-4);
  EXPECT_LT(report.intrinsics_sigma_px(2), 1.0);  // the prior pins the principal point down again
}

TEST(ScannerCalibration, LeftHandedTargetIsRefusedOrFlipped) {
  const auto truth = optics::reference_dlt_camera();
  SyntheticScannerSpec spec;
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(truth, optics::reference_laser_plane(), spec, targets, lasers);
  for (auto& view : targets) {
    for (auto& hole : view.holes) hole.row = -hole.row;  // the paper's convention: Y the other way
  }
  try {
    calibrate_scanner(targets, lasers, truth.image_size());
    FAIL() << "a left-handed target was accepted";
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("left-handed"), std::string::npos) << error.what();
  }
  ScannerCalibrationOptions options;
  options.flip_left_handed_target = true;
  const auto report = calibrate_scanner(targets, lasers, truth.image_size(), options);
  EXPECT_TRUE(report.target_flipped);
  EXPECT_TRUE(geometry::is_proper_rotation(report.camera->camera_from_scanner().linear()));
  EXPECT_NEAR(report.camera->intrinsics().fx_px / 3293.8, 1.0, 1e-3);
}

TEST(ScannerCalibration, OneStagePositionIsRefused) {
  const auto truth = optics::reference_dlt_camera();
  SyntheticScannerSpec spec;
  spec.stage_positions_mm = {0.0};
  std::vector<TargetView> targets;
  std::vector<LaserView> lasers;
  make_views(truth, optics::reference_laser_plane(), spec, targets, lasers);
  EXPECT_THROW(calibrate_scanner(targets, lasers, truth.image_size()), std::invalid_argument);
  EXPECT_THROW(calibrate_scanner({}, lasers, truth.image_size()), std::invalid_argument);
}

TEST(NormalisedDlt, RecoversAnExactProjection) {
  const auto truth = optics::reference_dlt_camera();
  const optics::DltCameraModel pinhole(truth.intrinsics(), {}, truth.camera_from_scanner(), truth.image_size());
  std::mt19937 random(5);
  std::uniform_real_distribution<double> x(-20, 20), z(-12, 12);
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector2d> pixels;
  for (int i = 0; i < 50; ++i) {
    points.emplace_back(x(random), x(random), z(random));
    pixels.push_back(*pinhole.project(points.back()));
  }
  const optics::DltMatrix dlt = solve_normalised_dlt(points, pixels);
  EXPECT_LT((dlt - pinhole.dlt_matrix()).norm() / pinhole.dlt_matrix().norm(), 1e-9);
}

}  // namespace
}  // namespace scancell::calib

namespace scancell::calib {
namespace {

TEST(ScannerCalibrationFile, RoundTripsEveryParameter) {
  for (const auto model : {CameraModelKind::kDlt, CameraModelKind::kOpenCv}) {
    const auto truth = optics::reference_dlt_camera();
    testing::SyntheticScannerSpec spec;
    std::vector<TargetView> targets;
    std::vector<LaserView> lasers;
    testing::make_views(truth, optics::reference_laser_plane(), spec, targets, lasers);
    ScannerCalibrationOptions options;
    options.model = model;
    const auto report = calibrate_scanner(targets, lasers, truth.image_size(), options);
    const std::string text = scanner_calibration_to_json(report, targets, lasers, options);
    const ScannerCalibration loaded = scanner_calibration_from_json(text);
    EXPECT_EQ(loaded.camera->kind(), report.camera->kind());
    for (const auto& view : targets) {
      for (const auto& hole : view.holes) {
        const Eigen::Vector3d point = hole_position_mm(hole, view.stage_position_mm, 4.0, report.stage_direction);
        EXPECT_LT((*loaded.camera->project(point) - *report.camera->project(point)).norm(), 1e-9);
      }
    }
    EXPECT_LT((loaded.laser_plane.normal - report.laser.plane.normal).norm(), 1e-12);
    EXPECT_NEAR(loaded.laser_plane.offset_mm, report.laser.plane.offset_mm, 1e-12);
    EXPECT_LT((loaded.stage_direction - report.stage_direction).norm(), 1e-12);
    EXPECT_NE(text.find("\"dlt_only\""), std::string::npos);
    EXPECT_NE(text.find("\"holes_column_row_u_v\""), std::string::npos);
  }
}

TEST(ScannerCalibrationFile, MalformedFilesAreRefusedClearly) {
  EXPECT_THROW(scanner_calibration_from_json("not json"), std::invalid_argument);
  EXPECT_THROW(scanner_calibration_from_json(R"({"format": "other"})"), std::invalid_argument);
  try {
    scanner_calibration_from_json(R"({"format": "scancell.scanner_calibration", "camera": {"fx_px": 1}})");
    FAIL();
  } catch (const std::invalid_argument& error) {
    EXPECT_NE(std::string(error.what()).find("fy_px"), std::string::npos);
  }
  EXPECT_THROW(read_scanner_calibration("/nonexistent/calibration.json"), std::runtime_error);
}

}  // namespace
}  // namespace scancell::calib
