#include "simulators/scene_shapes.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace scancell::simulators {

namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Vector3d facing(const Eigen::Vector3d& normal, const Eigen::Vector3d& direction) {
  return normal.dot(direction) > 0.0 ? Eigen::Vector3d(-normal) : normal;
}

}  // namespace

SphereShape::SphereShape(const Eigen::Vector3d& centre_mm, double radius_mm) : centre_(centre_mm), radius_(radius_mm) {
  if (!(radius_mm > 0.0) || !centre_mm.allFinite()) throw std::invalid_argument("sphere: radius must be > 0");
}

std::optional<ShapeHit> SphereShape::intersect(const ShapeRay& ray, double min_distance, double max_distance) const {
  // |o + t d − c|² = r², |d| = 1. The discriminant from the perpendicular offset (not b² − q) keeps full
  // precision for a small ball seen from afar.
  const Eigen::Vector3d offset = ray.origin - centre_;
  const double b = offset.dot(ray.direction);
  const Eigen::Vector3d perpendicular = offset - b * ray.direction;
  const double discriminant = radius_ * radius_ - perpendicular.squaredNorm();
  if (discriminant < 0.0) return std::nullopt;
  const double root = std::sqrt(discriminant);
  const double near = -b - root, far = -b + root;
  for (double t : {near, far}) {
    if (t > min_distance && t < max_distance) {
      ShapeHit hit;
      hit.distance = t;
      hit.normal = facing((ray.origin + t * ray.direction - centre_) / radius_, ray.direction);
      return hit;
    }
  }
  return std::nullopt;
}

PlaneShape::PlaneShape(double half_x_mm, double half_y_mm, double radius_mm)
    : half_x_(half_x_mm), half_y_(half_y_mm), radius_(radius_mm) {
  if (radius_mm <= 0.0 && !(half_x_mm > 0.0 && half_y_mm > 0.0)) {
    throw std::invalid_argument("plane: needs half sizes > 0 or a radius > 0");
  }
}

bool PlaneShape::inside(double x, double y) const {
  if (radius_ > 0.0) return x * x + y * y <= radius_ * radius_;
  return std::abs(x) <= half_x_ && std::abs(y) <= half_y_;
}

std::optional<ShapeHit> PlaneShape::intersect(const ShapeRay& ray, double min_distance, double max_distance) const {
  if (std::abs(ray.direction.z()) < 1e-12) return std::nullopt;
  const double t = -ray.origin.z() / ray.direction.z();
  if (!(t > min_distance && t < max_distance)) return std::nullopt;
  const Eigen::Vector3d point = ray.origin + t * ray.direction;
  if (!inside(point.x(), point.y())) return std::nullopt;
  return ShapeHit{t, facing(Eigen::Vector3d::UnitZ(), ray.direction)};
}

void HoleGrid::Check() const {
  if (rows < 1 || columns < 1 || !(pitch_mm > 0) || !(hole_radius_mm > 0) || hole_radius_mm * 2 >= pitch_mm ||
      margin_mm < 0) {
    throw std::invalid_argument("hole grid: needs rows, columns >= 1, pitch > 0, 0 < 2 hole_radius < pitch");
  }
}

HoleBlockShape::HoleBlockShape(const HoleGrid& grid) : grid_(grid) { grid_.Check(); }

bool HoleBlockShape::on_plate(double x, double y) const {
  return x >= -grid_.margin_mm && x <= (grid_.columns - 1) * grid_.pitch_mm + grid_.margin_mm &&
         y >= -grid_.margin_mm && y <= (grid_.rows - 1) * grid_.pitch_mm + grid_.margin_mm;
}

double HoleBlockShape::distance_to_hole_rim(double x, double y) const {
  const int column = std::clamp(static_cast<int>(std::lround(x / grid_.pitch_mm)), 0, grid_.columns - 1);
  const int row = std::clamp(static_cast<int>(std::lround(y / grid_.pitch_mm)), 0, grid_.rows - 1);
  return std::hypot(x - column * grid_.pitch_mm, y - row * grid_.pitch_mm) - grid_.hole_radius_mm;
}

std::optional<ShapeHit> HoleBlockShape::intersect(const ShapeRay& ray, double min_distance, double max_distance) const {
  if (std::abs(ray.direction.z()) < 1e-12) return std::nullopt;
  const double t = -ray.origin.z() / ray.direction.z();
  if (!(t > min_distance && t < max_distance)) return std::nullopt;
  const Eigen::Vector3d point = ray.origin + t * ray.direction;
  if (!on_plate(point.x(), point.y()) || distance_to_hole_rim(point.x(), point.y()) < 0.0) return std::nullopt;
  return ShapeHit{t, facing(Eigen::Vector3d::UnitZ(), ray.direction)};
}

double HoleBlockShape::albedo_at(const Eigen::Vector3d& point) const {
  if (!on_plate(point.x(), point.y())) return 0.0;
  return distance_to_hole_rim(point.x(), point.y()) < 0.0 ? 0.0 : 1.0;
}

double FreeformSurface::height(double x, double y) const {
  double z = 0.0;
  for (const Bump& bump : bumps) {
    const double dx = x - bump.x_mm, dy = y - bump.y_mm;
    z += bump.amplitude_mm * std::exp(-(dx * dx + dy * dy) / (2.0 * bump.sigma_mm * bump.sigma_mm));
  }
  z += wave_amplitude_mm * std::sin(2.0 * kPi * x / wave_length_mm + wave_phase_rad) *
       std::cos(kPi * y / (2.0 * half_y_mm));
  return z;
}

Eigen::Vector2d FreeformSurface::gradient(double x, double y) const {
  Eigen::Vector2d g = Eigen::Vector2d::Zero();
  for (const Bump& bump : bumps) {
    const double dx = x - bump.x_mm, dy = y - bump.y_mm, s2 = bump.sigma_mm * bump.sigma_mm;
    const double value = bump.amplitude_mm * std::exp(-(dx * dx + dy * dy) / (2.0 * s2));
    g += Eigen::Vector2d(-dx / s2 * value, -dy / s2 * value);
  }
  const double kx = 2.0 * kPi / wave_length_mm, ky = kPi / (2.0 * half_y_mm);
  g.x() += wave_amplitude_mm * kx * std::cos(kx * x + wave_phase_rad) * std::cos(ky * y);
  g.y() -= wave_amplitude_mm * ky * std::sin(kx * x + wave_phase_rad) * std::sin(ky * y);
  return g;
}

double FreeformSurface::height_bound() const {
  double bound = std::abs(wave_amplitude_mm);
  for (const Bump& bump : bumps) bound += std::abs(bump.amplitude_mm);
  return bound;
}

double FreeformSurface::slope_bound() const {
  // max |d/dr a exp(−r²/2s²)| = |a| / (s √e); the wave's gradient is bounded by its two components.
  double bound = std::abs(wave_amplitude_mm) * std::hypot(2.0 * kPi / wave_length_mm, kPi / (2.0 * half_y_mm));
  for (const Bump& bump : bumps) bound += std::abs(bump.amplitude_mm) / (bump.sigma_mm * std::sqrt(std::exp(1.0)));
  return bound;
}

void FreeformSurface::Check() const {
  if (!(half_x_mm > 0 && half_y_mm > 0 && wave_length_mm > 0)) {
    throw std::invalid_argument("freeform: half sizes and wave length must be > 0");
  }
  for (const Bump& bump : bumps) {
    if (!(bump.sigma_mm > 0)) throw std::invalid_argument("freeform: every bump needs sigma_mm > 0");
  }
}

FreeformShape::FreeformShape(const FreeformSurface& surface)
    : surface_(surface), height_bound_(surface.height_bound()), slope_bound_(surface.slope_bound()) {
  surface_.Check();
}

double FreeformShape::surface_distance(const Eigen::Vector3d& point) const {
  return point.z() - surface_.height(point.x(), point.y());
}

std::optional<ShapeHit> FreeformShape::intersect(const ShapeRay& ray, double min_distance, double max_distance) const {
  // Clip the ray to the bounding box of the surface.
  const Eigen::Vector3d low(-surface_.half_x_mm, -surface_.half_y_mm, -height_bound_ - 1e-6);
  const Eigen::Vector3d high(surface_.half_x_mm, surface_.half_y_mm, height_bound_ + 1e-6);
  double enter = min_distance, leave = max_distance;
  for (int axis = 0; axis < 3; ++axis) {
    if (std::abs(ray.direction[axis]) < 1e-15) {
      if (ray.origin[axis] < low[axis] || ray.origin[axis] > high[axis]) return std::nullopt;
      continue;
    }
    double t0 = (low[axis] - ray.origin[axis]) / ray.direction[axis];
    double t1 = (high[axis] - ray.origin[axis]) / ray.direction[axis];
    if (t0 > t1) std::swap(t0, t1);
    enter = std::max(enter, t0);
    leave = std::min(leave, t1);
    if (enter > leave) return std::nullopt;
  }
  // g(t) = z(t) − h(x(t), y(t)) changes by at most |d_z| + L |d_xy| per mm of t: stepping by |g| / that
  // bound never jumps over the first root (sphere tracing on a Lipschitz function).
  const double rate = std::abs(ray.direction.z()) + slope_bound_ * ray.direction.head<2>().norm();
  auto g = [&](double t) {
    const Eigen::Vector3d p = ray.origin + t * ray.direction;
    return p.z() - surface_.height(p.x(), p.y());
  };
  double t = enter;
  double value = g(t);
  const double side = value >= 0.0 ? 1.0 : -1.0;
  for (int step = 0; step < 10000; ++step) {
    if (std::abs(value) < 1e-4) break;
    t += std::abs(value) / rate * 0.999;
    if (t > leave) return std::nullopt;
    value = g(t);
    if (value * side < 0.0) break;  // crossed (only by rounding)
  }
  // Newton on g to machine precision.
  for (int iteration = 0; iteration < 20; ++iteration) {
    const Eigen::Vector3d p = ray.origin + t * ray.direction;
    const Eigen::Vector2d grad = surface_.gradient(p.x(), p.y());
    const double derivative = ray.direction.z() - grad.dot(ray.direction.head<2>());
    if (std::abs(derivative) < 1e-12) break;
    const double delta = g(t) / derivative;
    t -= delta;
    if (std::abs(delta) < 1e-12) break;
  }
  if (!(t > min_distance && t < max_distance)) return std::nullopt;
  const Eigen::Vector3d p = ray.origin + t * ray.direction;
  if (std::abs(p.x()) > surface_.half_x_mm || std::abs(p.y()) > surface_.half_y_mm) return std::nullopt;
  const Eigen::Vector2d grad = surface_.gradient(p.x(), p.y());
  return ShapeHit{t, facing(Eigen::Vector3d(-grad.x(), -grad.y(), 1.0).normalized(), ray.direction)};
}

}  // namespace scancell::simulators
