#include "optics/opencv_camera_model.h"

#include <cmath>
#include <stdexcept>

namespace scancell::optics {

OpenCvCameraModel::OpenCvCameraModel(const PinholeIntrinsics& intrinsics, const OpenCvDistortion& distortion,
                                     const Eigen::Isometry3d& camera_from_scanner, const ImageSize& image_size)
    : CameraModel(intrinsics, camera_from_scanner, image_size), distortion_(distortion) {
  if (intrinsics.skew != 0.0) throw std::invalid_argument("OpenCV camera model: skew must be 0");
  const double values[] = {distortion.k1, distortion.k2, distortion.p1, distortion.p2, distortion.k3};
  for (double value : values) {
    if (!std::isfinite(value)) throw std::invalid_argument("OpenCV camera model: distortion must be finite");
  }
}

Eigen::Vector2d OpenCvCameraModel::distort_pixel(const Eigen::Vector2d& ideal_pixel) const {
  const double x = (ideal_pixel.x() - intrinsics_.cx_px) / intrinsics_.fx_px;
  const double y = (ideal_pixel.y() - intrinsics_.cy_px) / intrinsics_.fy_px;
  const double r2 = x * x + y * y;
  const auto& d = distortion_;
  const double radial = 1.0 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  const double xd = x * radial + 2.0 * d.p1 * x * y + d.p2 * (r2 + 2.0 * x * x);
  const double yd = y * radial + d.p1 * (r2 + 2.0 * y * y) + 2.0 * d.p2 * x * y;
  return {intrinsics_.fx_px * xd + intrinsics_.cx_px, intrinsics_.fy_px * yd + intrinsics_.cy_px};
}

}  // namespace scancell::optics
