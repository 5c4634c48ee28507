#include "optics/camera_model.h"

#include <cmath>
#include <stdexcept>

#include "geometry/rigid_transform.h"

namespace scancell::optics {

Eigen::Matrix3d PinholeIntrinsics::matrix() const {
  Eigen::Matrix3d camera_matrix;
  camera_matrix << fx_px, skew, cx_px, 0.0, fy_px, cy_px, 0.0, 0.0, 1.0;
  return camera_matrix;
}

PinholeIntrinsics PinholeIntrinsics::from_matrix(const Eigen::Matrix3d& camera_matrix) {
  const Eigen::Matrix3d k = camera_matrix / camera_matrix(2, 2);
  PinholeIntrinsics intrinsics;
  intrinsics.fx_px = k(0, 0);
  intrinsics.fy_px = k(1, 1);
  intrinsics.cx_px = k(0, 2);
  intrinsics.cy_px = k(1, 2);
  intrinsics.skew = k(0, 1);
  return intrinsics;
}

void PinholeIntrinsics::Check() const {
  const bool finite = std::isfinite(fx_px) && std::isfinite(fy_px) && std::isfinite(cx_px) && std::isfinite(cy_px) &&
                      std::isfinite(skew);
  if (!finite || fx_px <= 0.0 || fy_px <= 0.0) {
    throw std::invalid_argument("camera intrinsics: focal lengths must be positive and all values finite");
  }
}

CameraModel::CameraModel(const PinholeIntrinsics& intrinsics, const Eigen::Isometry3d& camera_from_scanner,
                         const ImageSize& image_size)
    : intrinsics_(intrinsics), camera_from_scanner_(camera_from_scanner), image_size_(image_size) {
  intrinsics_.Check();
  if (!geometry::is_proper_rotation(camera_from_scanner_.linear(), 1e-6)) {
    throw std::invalid_argument(
        "camera_from_scanner is not a proper rotation (det must be +1): the scanner frame must be "
        "right-handed (the paper's printed R_w has det -1; flip the target's definition)");
  }
  if (image_size_.width_px < 0 || image_size_.height_px < 0) {
    throw std::invalid_argument("camera image size must not be negative");
  }
}

std::optional<Eigen::Vector2d> CameraModel::project(const Eigen::Vector3d& point_scanner_mm) const {
  const Eigen::Vector3d point_camera = camera_from_scanner_ * point_scanner_mm;
  if (!(point_camera.z() > 0.0)) return std::nullopt;
  const double x = point_camera.x() / point_camera.z();
  const double y = point_camera.y() / point_camera.z();
  // Paper eq. (3)/(5): ideal pixel, then eq. (7): the distortion on top.
  const Eigen::Vector2d ideal(intrinsics_.fx_px * x + intrinsics_.skew * y + intrinsics_.cx_px,
                              intrinsics_.fy_px * y + intrinsics_.cy_px);
  return distort_pixel(ideal);
}

Ray3 CameraModel::ray_from_pixel(const Eigen::Vector2d& distorted_pixel) const {
  return ray_from_ideal_pixel(undistort_pixel(distorted_pixel));
}

Ray3 CameraModel::ray_from_ideal_pixel(const Eigen::Vector2d& ideal) const {
  const double y = (ideal.y() - intrinsics_.cy_px) / intrinsics_.fy_px;
  const double x = (ideal.x() - intrinsics_.cx_px - intrinsics_.skew * y) / intrinsics_.fx_px;
  const Eigen::Isometry3d scanner_from_camera = camera_from_scanner_.inverse();
  Ray3 ray;
  ray.origin_mm = scanner_from_camera.translation();
  ray.direction = (scanner_from_camera.linear() * Eigen::Vector3d(x, y, 1.0)).normalized();
  return ray;
}

Eigen::Vector2d CameraModel::undistort_pixel(const Eigen::Vector2d& distorted_pixel) const {
  // Newton's method on distort(ideal) = observed with a numeric Jacobian; the start is the observation,
  // which is within a few pixels for any lens this scanner uses. OpenCV's undistortPoints iterates a fixed
  // point 5 times by default, which is not exact enough for sub-pixel triangulation.
  Eigen::Vector2d ideal = distorted_pixel;
  constexpr double kStep = 1e-3;
  for (int iteration = 0; iteration < 30; ++iteration) {
    const Eigen::Vector2d error = distort_pixel(ideal) - distorted_pixel;
    if (error.norm() < 1e-11) break;
    Eigen::Matrix2d jacobian;
    jacobian.col(0) =
        (distort_pixel(ideal + Eigen::Vector2d(kStep, 0)) - distort_pixel(ideal - Eigen::Vector2d(kStep, 0))) /
        (2 * kStep);
    jacobian.col(1) =
        (distort_pixel(ideal + Eigen::Vector2d(0, kStep)) - distort_pixel(ideal - Eigen::Vector2d(0, kStep))) /
        (2 * kStep);
    const double determinant = jacobian.determinant();
    if (!(std::abs(determinant) > 1e-12)) break;  // distortion folds over: leave the best value so far
    ideal -= jacobian.inverse() * error;
  }
  return ideal;
}

}  // namespace scancell::optics
