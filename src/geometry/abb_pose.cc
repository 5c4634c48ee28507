#include "geometry/abb_pose.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace scancell::geometry {

std::string check_abb_pose(const AbbPose& pose) {
  for (double value : {pose.x_mm, pose.y_mm, pose.z_mm, pose.q1, pose.q2, pose.q3, pose.q4}) {
    if (!std::isfinite(value)) return "pose has a non-finite number";
  }
  const double norm = std::sqrt(pose.q1 * pose.q1 + pose.q2 * pose.q2 + pose.q3 * pose.q3 + pose.q4 * pose.q4);
  if (std::abs(norm - 1.0) > kAbbQuaternionNormTolerance) {
    return "quaternion norm " + std::to_string(norm) + " is not 1 (tolerance 1e-3)";
  }
  return {};
}

Isometry3 isometry_from_abb_pose(const AbbPose& pose) {
  const std::string problem = check_abb_pose(pose);
  if (!problem.empty()) throw std::invalid_argument("invalid ABB pose: " + problem);
  // Eigen's constructor takes (w, x, y, z), the same order as ABB's q1..q4.
  const Quaternion rotation(pose.q1, pose.q2, pose.q3, pose.q4);
  return make_isometry(rotation, Vector3(pose.x_mm, pose.y_mm, pose.z_mm));
}

AbbPose abb_pose_from_isometry(const Isometry3& transform) {
  Quaternion rotation(transform.linear());
  rotation.normalize();
  if (rotation.w() < 0.0) rotation.coeffs() *= -1.0;
  const Vector3& t = transform.translation();
  return AbbPose{t.x(), t.y(), t.z(), rotation.w(), rotation.x(), rotation.y(), rotation.z()};
}

Matrix3 rotation_from_euler_zyx(double anglez_rad, double angley_rad, double anglex_rad) {
  return (Eigen::AngleAxisd(anglez_rad, Vector3::UnitZ()) * Eigen::AngleAxisd(angley_rad, Vector3::UnitY()) *
          Eigen::AngleAxisd(anglex_rad, Vector3::UnitX()))
      .toRotationMatrix();
}

EulerZyx euler_zyx_from_rotation(const Matrix3& r) {
  // R = Rz·Ry·Rx gives r20 = −sin(y), r21 = cos(y) sin(x), r22 = cos(y) cos(x), r10 = sin(z) cos(y),
  // r00 = cos(z) cos(y). Eigen's eulerAngles() restricts the first angle to [0, π], which is not ABB's
  // convention, so the angles are taken here directly.
  EulerZyx angles;
  const double sin_y = std::clamp(-r(2, 0), -1.0, 1.0);
  angles.angley_rad = std::asin(sin_y);
  const double cos_y = std::sqrt(r(2, 1) * r(2, 1) + r(2, 2) * r(2, 2));
  if (cos_y > 1e-12) {
    angles.anglex_rad = std::atan2(r(2, 1), r(2, 2));
    angles.anglez_rad = std::atan2(r(1, 0), r(0, 0));
  } else {
    // Gimbal lock: only z − x (y = +90°) or z + x (y = −90°) is defined; put it all into z.
    angles.anglex_rad = 0.0;
    angles.anglez_rad = std::atan2(-r(0, 1), r(1, 1));
  }
  return angles;
}

}  // namespace scancell::geometry
