#pragma once
// The OpenCV pinhole model with radial and tangential distortion (k1, k2, p1, p2, k3), in normalised
// image coordinates, exactly as cv::projectPoints / cv::calibrateCamera define it:
//   x' = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
//   y' = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y
// Implemented here on Eigen rather than by calling OpenCV, so the interface stays OpenCV-free and a
// single point costs no cv::Mat; the tests check it against cv::projectPoints and cv::undistortPoints.

#include "optics/camera_model.h"

namespace scancell::optics {

struct OpenCvDistortion {
  double k1 = 0.0, k2 = 0.0, p1 = 0.0, p2 = 0.0, k3 = 0.0;  // OpenCV's order in distCoeffs
};

class OpenCvCameraModel final : public CameraModel {
 public:
  // intrinsics.skew must be 0 (OpenCV's projectPoints ignores it).
  OpenCvCameraModel(const PinholeIntrinsics& intrinsics, const OpenCvDistortion& distortion,
                    const Eigen::Isometry3d& camera_from_scanner, const ImageSize& image_size);

  std::string kind() const override { return "opencv"; }
  std::unique_ptr<CameraModel> clone() const override { return std::make_unique<OpenCvCameraModel>(*this); }
  Eigen::Vector2d distort_pixel(const Eigen::Vector2d& ideal_pixel) const override;

  const OpenCvDistortion& distortion() const { return distortion_; }

 private:
  OpenCvDistortion distortion_;
};

}  // namespace scancell::optics
