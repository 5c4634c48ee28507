#pragma once
// ABB pose conventions (abb-link.md): a pose is x, y, z in mm and the quaternion q1..q4 with w first, as in
// a RAPID robtarget; orientations given as Euler angles use ABB's OrientZYX order, R = Rz(z)·Ry(y)·Rx(x).

#include <string>

#include "geometry/rigid_transform.h"

namespace scancell::geometry {

struct AbbPose {
  double x_mm = 0.0;
  double y_mm = 0.0;
  double z_mm = 0.0;
  double q1 = 1.0;  // w
  double q2 = 0.0;  // x
  double q3 = 0.0;  // y
  double q4 = 0.0;  // z
};

// The controller's tolerance on a quaternion's norm (abb-link.md status −1).
inline constexpr double kAbbQuaternionNormTolerance = 1e-3;

// Why a pose is not acceptable, or an empty string when it is: a non-finite number or a quaternion whose
// norm is off by more than kAbbQuaternionNormTolerance.
std::string check_abb_pose(const AbbPose& pose);

// Pose → isometry (the quaternion is normalised). Throws std::invalid_argument when check_abb_pose fails.
Isometry3 isometry_from_abb_pose(const AbbPose& pose);

// Isometry → pose, with the quaternion's sign chosen so that q1 >= 0 (q and −q are the same rotation).
AbbPose abb_pose_from_isometry(const Isometry3& transform);

// ABB OrientZYX: R = Rz(anglez)·Ry(angley)·Rx(anglex), angles in radians.
Matrix3 rotation_from_euler_zyx(double anglez_rad, double angley_rad, double anglex_rad);

struct EulerZyx {
  double anglez_rad = 0.0;
  double angley_rad = 0.0;
  double anglex_rad = 0.0;
};
// The inverse of rotation_from_euler_zyx, angley in [−π/2, π/2]. At angley = ±π/2 (gimbal lock) anglex is
// set to 0 and the whole remaining rotation is put into anglez.
EulerZyx euler_zyx_from_rotation(const Matrix3& rotation);

}  // namespace scancell::geometry
