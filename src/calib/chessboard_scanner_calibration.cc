#include "calib/chessboard_scanner_calibration.h"

#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <stdexcept>

#include "geometry/rigid_transform.h"

namespace scancell::calib {
namespace {

Eigen::Isometry3d isometry_from_cv(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat rotation_cv;
  cv::Rodrigues(rvec, rotation_cv);
  Eigen::Matrix3d rotation;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) rotation(r, c) = rotation_cv.at<double>(r, c);
  }
  return geometry::make_isometry(rotation, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
}

}  // namespace

void ChessboardCalibrationOptions::Check() const {
  if (inner_columns < 2 || inner_rows < 2 || !(square_mm > 0.0)) {
    throw std::invalid_argument("chessboard calibration: at least 2x2 inner corners and a positive square size");
  }
  laser_plane.Check();
}

ScannerCalibrationReport calibrate_scanner_chessboard(const std::vector<ChessboardView>& views,
                                                      const optics::ImageSize& image_size,
                                                      const ChessboardCalibrationOptions& options) {
  options.Check();
  if (views.size() < 3) throw std::invalid_argument("chessboard calibration: needs 3 or more board poses");
  const size_t corner_count = static_cast<size_t>(options.inner_columns) * options.inner_rows;
  std::vector<cv::Point3f> board;
  for (int r = 0; r < options.inner_rows; ++r) {
    for (int c = 0; c < options.inner_columns; ++c) {
      board.emplace_back(static_cast<float>(c * options.square_mm), static_cast<float>(r * options.square_mm), 0.0f);
    }
  }
  std::vector<std::vector<cv::Point3f>> object_points;
  std::vector<std::vector<cv::Point2f>> image_points;
  for (const auto& view : views) {
    if (view.corners.size() != corner_count) {
      throw std::invalid_argument("chessboard calibration: view " + view.source + " has " +
                                  std::to_string(view.corners.size()) + " corners, expected " +
                                  std::to_string(corner_count));
    }
    std::vector<cv::Point2f> corners;
    for (const auto& corner : view.corners)
      corners.emplace_back(static_cast<float>(corner.x()), static_cast<float>(corner.y()));
    object_points.push_back(board);
    image_points.push_back(corners);
  }
  cv::Mat camera_matrix, distortion;
  std::vector<cv::Mat> rvecs, tvecs;
  cv::calibrateCamera(object_points, image_points, cv::Size(image_size.width_px, image_size.height_px), camera_matrix,
                      distortion, rvecs, tvecs, 0,
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-12));

  optics::PinholeIntrinsics intrinsics;
  intrinsics.fx_px = camera_matrix.at<double>(0, 0);
  intrinsics.fy_px = camera_matrix.at<double>(1, 1);
  intrinsics.cx_px = camera_matrix.at<double>(0, 2);
  intrinsics.cy_px = camera_matrix.at<double>(1, 2);
  optics::OpenCvDistortion coefficients{distortion.at<double>(0), distortion.at<double>(1), distortion.at<double>(2),
                                        distortion.at<double>(3), distortion.at<double>(4)};
  std::vector<Eigen::Isometry3d> camera_from_board;
  for (size_t i = 0; i < views.size(); ++i) camera_from_board.push_back(isometry_from_cv(rvecs[i], tvecs[i]));

  ScannerCalibrationReport report;
  report.model = CameraModelKind::kOpenCv;
  auto camera = std::make_unique<optics::OpenCvCameraModel>(intrinsics, coefficients, camera_from_board[0], image_size);

  // Reprojection through our model and each view's pose (board_from_scanner = inverse(camera_from_board_i)
  // * camera_from_scanner).
  double sum_squares = 0.0;
  for (size_t i = 0; i < views.size(); ++i) {
    ReprojectionStatistics stats;
    double view_squares = 0.0;
    const Eigen::Isometry3d scanner_from_board = camera_from_board[0].inverse() * camera_from_board[i];
    for (size_t k = 0; k < corner_count; ++k) {
      const Eigen::Vector3d point = scanner_from_board * Eigen::Vector3d(board[k].x, board[k].y, 0.0);
      const auto projected = camera->project(point);
      const double error =
          projected ? (*projected - views[i].corners[k]).norm() : std::numeric_limits<double>::infinity();
      view_squares += error * error;
      stats.max_px = std::max(stats.max_px, error);
      ++stats.points;
    }
    stats.rms_px = std::sqrt(view_squares / stats.points);
    sum_squares += view_squares;
    report.reprojection.points += stats.points;
    report.reprojection.max_px = std::max(report.reprojection.max_px, stats.max_px);
    report.reprojection_per_view.push_back(stats);
  }
  report.reprojection.rms_px = std::sqrt(sum_squares / report.reprojection.points);

  // Laser points: stripe rays meet their view's board plane (in the scanner frame).
  std::vector<Eigen::Vector3d> points;
  std::vector<std::pair<size_t, Eigen::Vector2d>> sources;
  std::vector<optics::LaserPlane> board_planes;
  for (size_t i = 0; i < views.size(); ++i) {
    const Eigen::Isometry3d scanner_from_board = camera_from_board[0].inverse() * camera_from_board[i];
    const Eigen::Vector3d normal = scanner_from_board.linear().col(2);
    board_planes.push_back(optics::LaserPlane{normal, -normal.dot(scanner_from_board.translation())});
    for (const auto& pixel : views[i].stripe_pixels) {
      if (const auto point = optics::intersect(camera->ray_from_pixel(pixel), board_planes.back())) {
        points.push_back(*point);
        sources.emplace_back(i, pixel);
      }
    }
  }
  if (points.size() < 3) throw std::invalid_argument("chessboard calibration: fewer than 3 laser points on the boards");
  const PlaneFitReport fit = fit_plane_robust(points, options.laser_plane);
  report.laser.plane = optics::LaserPlane::from_coefficients(fit.plane.normal.x(), fit.plane.normal.y(),
                                                             fit.plane.normal.z(), fit.plane.offset_mm);
  report.laser.points = static_cast<int>(points.size());
  report.laser.inliers = fit.inlier_count;
  double sum_n = 0.0, sum_z = 0.0;
  int count_z = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const double distance = report.laser.plane.signed_distance_mm(points[i]);
    if (std::abs(distance) > fit.inlier_threshold_mm) continue;
    sum_n += distance * distance;
    if (const auto triangulated = optics::triangulate(*camera, report.laser.plane, sources[i].second)) {
      const double depth_error = board_planes[sources[i].first].signed_distance_mm(*triangulated);
      sum_z += depth_error * depth_error;
      ++count_z;
    }
  }
  report.laser.d_n_mm = std::sqrt(sum_n / std::max(1, fit.inlier_count));
  report.laser.d_z_mm = std::sqrt(sum_z / std::max(1, count_z));
  report.camera = std::move(camera);
  report.converged = true;
  report.solver_message = "cv::calibrateCamera";
  return report;
}

}  // namespace scancell::calib
