#include "geometry/rigid_transform.h"

#include <Eigen/SVD>
#include <stdexcept>

namespace scancell::geometry {

Isometry3 make_isometry(const Matrix3& rotation, const Vector3& translation_mm) {
  Isometry3 transform = Isometry3::Identity();
  transform.linear() = rotation;
  transform.translation() = translation_mm;
  return transform;
}

Isometry3 make_isometry(const Quaternion& rotation, const Vector3& translation_mm) {
  return make_isometry(rotation.normalized().toRotationMatrix(), translation_mm);
}

Isometry3 rotation_about_z(double angle_rad) {
  return make_isometry(Matrix3(Eigen::AngleAxisd(angle_rad, Vector3::UnitZ())), Vector3::Zero());
}

Isometry3 base_from_turned_table(const Isometry3& base_from_table, double table_angle_rad) {
  return base_from_table * rotation_about_z(table_angle_rad);
}

Isometry3 rotation_about_line(const Vector3& point_mm, const Vector3& axis, double angle_rad) {
  const Matrix3 rotation(Eigen::AngleAxisd(angle_rad, axis.normalized()));
  // p' = point + R (p - point)
  return make_isometry(rotation, point_mm - rotation * point_mm);
}

bool is_proper_rotation(const Matrix3& rotation, double tolerance) {
  const bool orthonormal = (rotation.transpose() * rotation - Matrix3::Identity()).cwiseAbs().maxCoeff() <= tolerance;
  return orthonormal && std::abs(rotation.determinant() - 1.0) <= tolerance;
}

Matrix3 nearest_rotation(const Matrix3& matrix) {
  if (matrix.determinant() <= 0.0) {
    throw std::invalid_argument("nearest_rotation: matrix has det <= 0 (a reflection or singular), not a rotation");
  }
  const Eigen::JacobiSVD<Matrix3> svd(matrix, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
}

TransformDifference difference(const Isometry3& a, const Isometry3& b) {
  TransformDifference result;
  result.translation_mm = (a.translation() - b.translation()).norm();
  result.rotation_rad = Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle();
  return result;
}

}  // namespace scancell::geometry
