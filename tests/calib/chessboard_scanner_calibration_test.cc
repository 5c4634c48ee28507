#include "calib/chessboard_scanner_calibration.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <random>

#include "geometry/rigid_transform.h"
#include "optics/reference_scanner.h"

namespace scancell::calib {
namespace {

// Board poses around the reference scanner's field: tilted up to ~25° about both axes (calibrateCamera
// needs the tilts), at depths over the ±12 mm depth of field; corners and the laser line on each board
// projected with the true OpenCV camera, with 0.05 px corner noise and 0.2 px stripe noise.
TEST(ChessboardScannerCalibration, RecoversTheCameraAndTheLaserPlane) {
  const auto truth = optics::reference_opencv_camera();
  const auto plane = optics::reference_laser_plane();
  ChessboardCalibrationOptions options;  // 9 x 6 inner corners, 4 mm squares
  std::mt19937 random(61);
  std::normal_distribution<double> corner_noise(0.0, 0.05), stripe_noise(0.0, 0.2);
  const double tilts_deg[][3] = {{0, 0, 0},   {20, 0, -8},   {-20, 0, 8},    {0, 20, 4},    {0, -20, -4},
                                 {15, 15, 0}, {-15, 15, 10}, {15, -15, -10}, {-12, -18, 6}, {25, 5, 0}};
  std::vector<ChessboardView> views;
  std::vector<Eigen::Isometry3d> scanner_from_board;
  for (const auto& tilt : tilts_deg) {
    // Board centre on the optical axis region, rotated about its centre.
    const Eigen::Matrix3d rotation =
        (Eigen::AngleAxisd(geometry::radians_from_degrees(tilt[0]), Eigen::Vector3d::UnitX()) *
         Eigen::AngleAxisd(geometry::radians_from_degrees(tilt[1]), Eigen::Vector3d::UnitY()))
            .toRotationMatrix();
    const Eigen::Vector3d centre(0.0, 0.0, tilt[2]);
    const Eigen::Vector3d board_centre(16.0, 10.0, 0.0);  // middle of the 9 x 6 corners at 4 mm
    const Eigen::Isometry3d pose = geometry::make_isometry(rotation, centre - rotation * board_centre);
    ChessboardView view;
    for (int r = 0; r < options.inner_rows; ++r) {
      for (int c = 0; c < options.inner_columns; ++c) {
        const auto pixel = truth.project(pose * Eigen::Vector3d(c * 4.0, r * 4.0, 0.0));
        view.corners.push_back(*pixel + Eigen::Vector2d(corner_noise(random), corner_noise(random)));
      }
    }
    // The laser line on this board: points of the board plane that satisfy the laser plane.
    const Eigen::Vector3d board_normal = rotation.col(2), board_point = pose.translation();
    const Eigen::Vector3d line_direction = board_normal.cross(plane.normal).normalized();
    // A point on both planes: least-norm solution of the two plane equations.
    Eigen::Matrix<double, 2, 3> planes;
    planes << board_normal.transpose(), plane.normal.transpose();
    const Eigen::Vector2d offsets(board_normal.dot(board_point), -plane.offset_mm);
    const Eigen::Vector3d on_line = planes.transpose() * (planes * planes.transpose()).inverse() * offsets;
    for (double t = -15.0; t <= 15.0; t += 0.1) {
      const auto pixel = truth.project(on_line + t * line_direction);
      if (pixel && pixel->x() > 5 && pixel->x() < 1275 && pixel->y() > 5 && pixel->y() < 1019) {
        view.stripe_pixels.push_back(*pixel + Eigen::Vector2d(stripe_noise(random), 0.0));
      }
    }
    views.push_back(view);
    scanner_from_board.push_back(pose);
  }
  const auto report = calibrate_scanner_chessboard(views, truth.image_size(), options);
  const auto& k = report.camera->intrinsics();
  std::printf("chessboard: fx %.3f fy %.3f x0 %.3f y0 %.3f RMS %.4f px, d_n %.4f d_z %.4f mm, %d laser points\n",
              k.fx_px, k.fy_px, k.cx_px, k.cy_px, report.reprojection.rms_px, report.laser.d_n_mm, report.laser.d_z_mm,
              report.laser.points);
  EXPECT_NEAR(k.fx_px / 3293.8, 1.0, 5e-3);
  EXPECT_NEAR(k.fy_px / 3291.5, 1.0, 5e-3);
  EXPECT_NEAR(report.reprojection.rms_px, std::sqrt(2.0) * 0.05, 0.02);
  EXPECT_EQ(report.camera->kind(), "opencv");
  EXPECT_TRUE(geometry::is_proper_rotation(report.camera->camera_from_scanner().linear()));
  // The scanner frame is board 0's: compare the laser plane there.
  const Eigen::Isometry3d& board0 = scanner_from_board[0];
  const Eigen::Vector3d normal_board0 = board0.linear().transpose() * plane.normal;
  const double offset_board0 = plane.offset_mm + plane.normal.dot(board0.translation());
  EXPECT_LT((report.laser.plane.normal - normal_board0).norm(), 2e-3);
  EXPECT_NEAR(report.laser.plane.offset_mm, offset_board0, 0.05);
  EXPECT_LT(report.laser.d_n_mm, 0.015);
}

TEST(ChessboardScannerCalibration, BadInputIsRefused) {
  ChessboardCalibrationOptions options;
  EXPECT_THROW(calibrate_scanner_chessboard({}, {1280, 1024}, options), std::invalid_argument);
  std::vector<ChessboardView> views(3);
  views[0].corners.resize(10);
  EXPECT_THROW(calibrate_scanner_chessboard(views, {1280, 1024}, options), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::calib
