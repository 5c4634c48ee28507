#include "optics/laser_plane.h"

#include <cmath>
#include <stdexcept>

namespace scancell::optics {

LaserPlane LaserPlane::from_coefficients(double a, double b, double c, double d) {
  const Eigen::Vector3d normal(a, b, c);
  const double length = normal.norm();
  if (!(length > 1e-12) || !std::isfinite(length) || !std::isfinite(d)) {
    throw std::invalid_argument("laser plane: (a, b, c) must be a finite non-zero normal and d finite");
  }
  LaserPlane plane;
  plane.normal = normal / length;
  plane.offset_mm = d / length;
  return plane;
}

void LaserPlane::Check() const {
  if (!normal.allFinite() || !std::isfinite(offset_mm) || std::abs(normal.norm() - 1.0) > 1e-9) {
    throw std::invalid_argument("laser plane: normal must be unit length and all values finite");
  }
}

std::optional<Eigen::Vector3d> intersect(const Ray3& ray, const LaserPlane& plane) {
  const double cosine = plane.normal.dot(ray.direction);
  if (std::abs(cosine) < 1e-9) return std::nullopt;
  const double distance_mm = -plane.signed_distance_mm(ray.origin_mm) / cosine;
  if (!(distance_mm > 0.0)) return std::nullopt;
  return ray.point_at(distance_mm);
}

std::optional<Eigen::Vector3d> triangulate(const CameraModel& camera, const LaserPlane& plane,
                                           const Eigen::Vector2d& distorted_pixel) {
  return intersect(camera.ray_from_pixel(distorted_pixel), plane);
}

}  // namespace scancell::optics
