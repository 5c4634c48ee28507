#include "optics/dlt_camera_model.h"

#include <Eigen/LU>
#include <Eigen/QR>
#include <cmath>
#include <stdexcept>

namespace scancell::optics {

DltCameraModel::DltCameraModel(const PinholeIntrinsics& intrinsics, const DltDistortion& distortion,
                               const Eigen::Isometry3d& camera_from_scanner, const ImageSize& image_size)
    : CameraModel(intrinsics, camera_from_scanner, image_size), distortion_(distortion) {
  const double values[] = {distortion.k1, distortion.k2, distortion.k3, distortion.p1, distortion.p2};
  for (double value : values) {
    if (!std::isfinite(value)) throw std::invalid_argument("DLT camera model: distortion must be finite");
  }
}

DltCameraModel DltCameraModel::from_dlt_matrix(const DltMatrix& dlt, const DltDistortion& distortion,
                                               const ImageSize& image_size) {
  if (!dlt.allFinite()) throw std::invalid_argument("DLT matrix has non-finite entries");
  DltMatrix projection = dlt;
  if (projection(2, 3) < 0.0) projection = -projection;  // fix the free sign: scanner origin in front
  const Eigen::Matrix3d m = projection.leftCols<3>();
  const double determinant = m.determinant();
  if (!(std::abs(determinant) > 1e-300) || !std::isfinite(determinant)) {
    throw std::invalid_argument("DLT matrix is singular: the calibration points do not span 3D");
  }
  if (determinant < 0.0) {
    throw std::invalid_argument(
        "DLT matrix implies a left-handed scanner frame (det R_w = -1, as the paper's printed R_w): "
        "flip one axis of the target definition so that X x Y points along the stage direction");
  }
  // RQ decomposition m = K R through a QR of the row-reversed transpose.
  Eigen::Matrix3d reverse = Eigen::Matrix3d::Zero();
  reverse(0, 2) = reverse(1, 1) = reverse(2, 0) = 1.0;
  const Eigen::HouseholderQR<Eigen::Matrix3d> qr((reverse * m).transpose());
  const Eigen::Matrix3d q = qr.householderQ();
  const Eigen::Matrix3d u = qr.matrixQR().triangularView<Eigen::Upper>();
  Eigen::Matrix3d k = reverse * u.transpose() * reverse;
  Eigen::Matrix3d rotation = reverse * q.transpose();
  const Eigen::Vector3d signs(k(0, 0) < 0 ? -1.0 : 1.0, k(1, 1) < 0 ? -1.0 : 1.0, k(2, 2) < 0 ? -1.0 : 1.0);
  k = k * signs.asDiagonal();
  rotation = signs.asDiagonal() * rotation;
  const Eigen::Vector3d translation = k.inverse() * projection.col(3);
  Eigen::Isometry3d camera_from_scanner = Eigen::Isometry3d::Identity();
  camera_from_scanner.linear() = rotation;
  camera_from_scanner.translation() = translation;
  return DltCameraModel(PinholeIntrinsics::from_matrix(k), distortion, camera_from_scanner, image_size);
}

DltMatrix DltCameraModel::dlt_matrix() const {
  DltMatrix projection;
  projection.leftCols<3>() = camera_from_scanner_.linear();
  projection.col(3) = camera_from_scanner_.translation();
  projection = intrinsics_.matrix() * projection;
  return projection / projection(2, 3);
}

Eigen::Vector2d DltCameraModel::distort_pixel(const Eigen::Vector2d& ideal_pixel) const {
  // Paper eq. (7)–(8).
  const double x = ideal_pixel.x() - intrinsics_.cx_px;
  const double y = ideal_pixel.y() - intrinsics_.cy_px;
  const double r = x * x + y * y;
  const auto& d = distortion_;
  const double radial = r * (d.k1 + r * (d.k2 + r * d.k3));
  const double delta_x = x * radial + d.p1 * (2.0 * x * x + r) + d.p2 * (2.0 * x * y);
  const double delta_y = y * radial + d.p1 * (2.0 * x * y) + d.p2 * (2.0 * y * y + r);
  return {ideal_pixel.x() + delta_x, ideal_pixel.y() + delta_y};
}

}  // namespace scancell::optics
