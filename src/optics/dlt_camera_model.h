#pragma once
// The paper's camera model (section 2.1): the 11-parameter DLT, eq. (6) with L12 = 1, and its distortion
// in pixel units about the principal point (x0, y0), eq. (7)–(8):
//   X' = X_I − x0, Y' = Y_I − y0, r = X'² + Y'²   (the paper's r is the squared radius)
//   δx = k1 X' r + k2 X' r² + k3 X' r³ + p1 (2 X'² + r) + p2 (2 X' Y')
//   δy = k1 Y' r + k2 Y' r² + k3 Y' r³ + p1 (2 X' Y') + p2 (2 Y'² + r)
//   observed = ideal + δ(ideal)
// (The paper prints "p1(2X'Y)" in δy; 2X'Y' is meant.) Note the tangential terms are the transpose of
// OpenCV's (the paper's p1 pairs with x where OpenCV's p2 does), and k's are per pixel^2, ^4, ^6.
// The DLT matrix is held decomposed: L = K [R | T] / t_z with K from the intrinsics, so a DLT solved with
// skew decomposes exactly and every ray is the same as the matrix's.

#include <Eigen/Core>

#include "optics/camera_model.h"

namespace scancell::optics {

struct DltDistortion {
  double k1 = 0.0, k2 = 0.0, k3 = 0.0, p1 = 0.0, p2 = 0.0;  // the paper's order, pixel units
};

using DltMatrix = Eigen::Matrix<double, 3, 4>;

class DltCameraModel final : public CameraModel {
 public:
  DltCameraModel(const PinholeIntrinsics& intrinsics, const DltDistortion& distortion,
                 const Eigen::Isometry3d& camera_from_scanner, const ImageSize& image_size);

  // From the 11 DLT parameters as a 3x4 matrix (any scale; L(2,3) > 0 for a scanner-frame origin in front
  // of the camera). Decomposes L = K [R|T] by RQ; throws std::invalid_argument when the matrix implies a
  // left-handed scanner frame (det R = −1, as the paper's printed R_w) or is singular.
  static DltCameraModel from_dlt_matrix(const DltMatrix& dlt, const DltDistortion& distortion,
                                        const ImageSize& image_size);

  std::string kind() const override { return "dlt"; }
  std::unique_ptr<CameraModel> clone() const override { return std::make_unique<DltCameraModel>(*this); }
  Eigen::Vector2d distort_pixel(const Eigen::Vector2d& ideal_pixel) const override;

  const DltDistortion& distortion() const { return distortion_; }
  // L1..L11 as a 3x4 matrix with L12 = 1 (paper eq. 6).
  DltMatrix dlt_matrix() const;

 private:
  DltDistortion distortion_;
};

}  // namespace scancell::optics
