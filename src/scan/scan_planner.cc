#include "scan/scan_planner.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace scancell::scan {
namespace {

// The part [t0, t1] of the segment a + t (b − a), t in [0, 1], inside the sphere |p| ≤ radius and the box.
// Both are convex, so the kept part is one interval (or none).
bool clip_segment(const Vector3& a, const Vector3& b, double radius, const Vector3& box_min, const Vector3& box_max,
                  double& t0, double& t1) {
  t0 = 0.0;
  t1 = 1.0;
  const Vector3 d = b - a;
  // Box: slab by slab.
  for (int i = 0; i < 3; ++i) {
    if (std::abs(d[i]) < 1e-12) {
      if (a[i] < box_min[i] || a[i] > box_max[i]) return false;
      continue;
    }
    double lo = (box_min[i] - a[i]) / d[i];
    double hi = (box_max[i] - a[i]) / d[i];
    if (lo > hi) std::swap(lo, hi);
    t0 = std::max(t0, lo);
    t1 = std::min(t1, hi);
  }
  // Sphere: |a + t d|² ≤ r².
  const double qa = d.squaredNorm(), qb = 2.0 * a.dot(d), qc = a.squaredNorm() - radius * radius;
  const double discriminant = qb * qb - 4.0 * qa * qc;
  if (discriminant < 0.0) return false;
  const double root = std::sqrt(discriminant);
  t0 = std::max(t0, (-qb - root) / (2.0 * qa));
  t1 = std::min(t1, (-qb + root) / (2.0 * qa));
  return t1 > t0;
}

}  // namespace

MeasuringField measuring_field(const optics::CameraModel& camera, const optics::LaserPlane& plane,
                               double depth_of_field_mm) {
  if (!(depth_of_field_mm > 0)) throw std::invalid_argument("depth_of_field_mm must be positive");
  const auto& intrinsics = camera.intrinsics();
  const Eigen::Vector2d principal(intrinsics.cx_px, intrinsics.cy_px);
  // The principal point is an ideal pixel: distort it before asking for its ray.
  const auto center = optics::intersect(camera.ray_from_pixel(camera.distort_pixel(principal)), plane);
  if (!center) throw std::invalid_argument("the camera's optical axis does not meet the laser plane");
  MeasuringField field;
  field.center_mm = *center;
  field.sweep_direction = plane.normal;
  // Depth: the in-plane direction towards the camera; the laser line runs across it, in the plane.
  const Vector3 to_camera = camera.camera_centre_scanner_mm() - *center;
  const Vector3 depth = to_camera - to_camera.dot(plane.normal) * plane.normal;
  if (depth.norm() < 1e-9) throw std::invalid_argument("the camera looks along the laser plane's normal");
  field.depth_direction = depth.normalized();
  field.width_direction = plane.normal.cross(field.depth_direction).normalized();
  // The line's length in the image: walk out from the centre along ±width until the point leaves the image
  // (bisection on "projects inside the sensor").
  const auto inside = [&](const Vector3& point) {
    const auto pixel = camera.project(point);
    return pixel && pixel->x() >= 0 && pixel->y() >= 0 && pixel->x() <= camera.image_size().width_px - 1.0 &&
           pixel->y() <= camera.image_size().height_px - 1.0;
  };
  auto reach_along = [&](const Vector3& direction) {
    double in = 0.0, out = 1.0;
    while (inside(*center + out * direction) && out < 1e4) out *= 2.0;
    for (int i = 0; i < 60; ++i) {
      const double middle = 0.5 * (in + out);
      (inside(*center + middle * direction) ? in : out) = middle;
    }
    return in;
  };
  field.width_mm = reach_along(field.width_direction) + reach_along(-field.width_direction);
  field.depth_of_field_mm = depth_of_field_mm;
  return field;
}

void ScanPlanOptions::Check() const {
  for (int i = 0; i < 3; ++i) {
    if (!(box_min_table_mm[i] < box_max_table_mm[i])) throw std::invalid_argument("box: min must be below max");
  }
  if (table_angles_deg.empty()) throw std::invalid_argument("table_angles_deg: at least one angle");
  if (!(overlap >= 0.0 && overlap < 0.9)) throw std::invalid_argument("overlap must be in [0, 0.9)");
  if (!(run_in_mm >= 0.0)) throw std::invalid_argument("run_in_mm must not be negative");
  if (!(speed_mm_s > 0.0)) throw std::invalid_argument("speed_mm_s must be positive");
  if (!(reach_mm > 0.0)) throw std::invalid_argument("reach_mm must be positive");
  if (!(min_pass_mm > 0.0)) throw std::invalid_argument("min_pass_mm must be positive");
}

ScanPlan plan_scan(const ScanPlanOptions& options, const MeasuringField& field, const Isometry3& base_from_table,
                   const Isometry3& flange_from_scanner) {
  options.Check();
  // The scanner's orientation over the object: depth (towards the camera) = base +z, so the camera looks
  // down; the laser line along base x; the sweep along the plane normal, base ±y (right-handed).
  geometry::Matrix3 scanner_axes_in_base;
  const Vector3 width_base = Vector3::UnitX();
  const Vector3 depth_base = Vector3::UnitZ();
  // Solve R such that R·width = width_base and R·depth = depth_base (both pairs orthonormal).
  geometry::Matrix3 from, to;
  from << field.width_direction, field.depth_direction, field.width_direction.cross(field.depth_direction);
  to << width_base, depth_base, width_base.cross(depth_base);
  scanner_axes_in_base = to * from.transpose();
  const Vector3 sweep_base = scanner_axes_in_base * field.sweep_direction;

  ScanPlan plan;
  double intended_mm = 0.0, kept_mm = 0.0;
  const double step_x = field.width_mm * (1.0 - options.overlap);
  const double step_z = field.depth_of_field_mm * (1.0 - options.overlap);
  for (const double angle_deg : options.table_angles_deg) {
    // The box's corners where the table has turned them to, in base.
    const Isometry3 base_from_turned_table =
        base_from_table * geometry::rotation_about_z(geometry::radians_from_degrees(angle_deg));
    Vector3 lo = Vector3::Constant(1e300), hi = Vector3::Constant(-1e300);
    for (int corner = 0; corner < 8; ++corner) {
      const Vector3 p((corner & 1) ? options.box_max_table_mm.x() : options.box_min_table_mm.x(),
                      (corner & 2) ? options.box_max_table_mm.y() : options.box_min_table_mm.y(),
                      (corner & 4) ? options.box_max_table_mm.z() : options.box_min_table_mm.z());
      const Vector3 q = base_from_turned_table * p;
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
    const int columns = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / step_x)));
    const int layers = std::max(1, static_cast<int>(std::ceil((hi.z() - lo.z()) / step_z)));
    for (int layer = 0; layer < layers; ++layer) {
      // The field's centre sits at the layer's height, from the top down.
      const double z = hi.z() - field.depth_of_field_mm / 2.0 - layer * step_z;
      for (int column = 0; column < columns; ++column) {
        const double x = lo.x() + (hi.x() - lo.x()) * (column + 0.5) / columns;
        const double y_start = lo.y() - options.run_in_mm, y_end = hi.y() + options.run_in_mm;
        auto flange_at = [&](double y) {
          const Vector3 field_center_base(x, y, z);
          // base_from_scanner maps the field centre to the target point.
          const Isometry3 base_from_scanner =
              geometry::make_isometry(scanner_axes_in_base, field_center_base - scanner_axes_in_base * field.center_mm);
          return Isometry3(base_from_scanner * flange_from_scanner.inverse());
        };
        // Sweep along +sweep direction: start where the sweep enters the box.
        const bool forward = sweep_base.y() > 0;
        const Isometry3 start = flange_at(forward ? y_start : y_end);
        const Isometry3 end = flange_at(forward ? y_end : y_start);
        const double length = (end.translation() - start.translation()).norm();
        intended_mm += length;
        double t0 = 0, t1 = 1;
        const std::string label = "table " + std::to_string(static_cast<int>(std::lround(angle_deg))) + "°, layer " +
                                  std::to_string(layer + 1) + " of " + std::to_string(layers) + ", pass " +
                                  std::to_string(column + 1) + " of " + std::to_string(columns);
        if (!clip_segment(start.translation(), end.translation(), options.reach_mm, options.workspace_min_mm,
                          options.workspace_max_mm, t0, t1) ||
            (t1 - t0) * length < options.min_pass_mm) {
          plan.notes.push_back(label + ": out of the robot's reach, dropped");
          continue;
        }
        if (t0 > 0 || t1 < 1) plan.notes.push_back(label + ": trimmed to the robot's reach");
        ScanPass pass;
        pass.table_angle_deg = angle_deg;
        pass.start_base_from_flange = start;
        pass.end_base_from_flange = end;
        pass.start_base_from_flange.translation() = start.translation() + t0 * (end.translation() - start.translation());
        pass.end_base_from_flange.translation() = start.translation() + t1 * (end.translation() - start.translation());
        pass.speed_mm_s = options.speed_mm_s;
        pass.label = label;
        kept_mm += (t1 - t0) * length;
        plan.passes.push_back(pass);
      }
    }
  }
  plan.kept_length_fraction = intended_mm > 0 ? kept_mm / intended_mm : 0.0;
  return plan;
}

}  // namespace scancell::scan
