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
  if (!scanner_yaws_deg.empty() && scanner_yaws_deg.size() != 1 && scanner_yaws_deg.size() != table_angles_deg.size()) {
    throw std::invalid_argument("scanner_yaws_deg: one yaw, or one per table angle");
  }
  for (const double yaw : scanner_yaws_deg) {
    if (!std::isfinite(yaw)) throw std::invalid_argument("scanner_yaws_deg: not a number");
  }
}

namespace {

// Spacing of the checked points along a pass when the kinematics trim it (the straight-path check itself
// keeps the controller's finer step).
constexpr double kReachCheckStepMm = 10.0;

// Joints to seed the inverse kinematics with: facing the target, elbow up, wrist bent (the configuration a
// scan is taught in), so that every pass starts in the same configuration family.
geometry::JointsDeg seed_joints_for(const Vector3& flange_position_mm) {
  return {geometry::degrees_from_radians(std::atan2(flange_position_mm.y(), flange_position_mm.x())),
          20.0,
          10.0,
          0.0,
          60.0,
          0.0};
}

// Trims the straight pass [start, end] to the longest part the arm can drive: reachable points (sampled)
// in one run, then the straight path's own check from the start's joints. Returns the kept [t0, t1] of the
// pass and the start joints, or nothing.
struct KinematicTrim {
  double t0 = 0.0, t1 = 1.0;
  geometry::JointsDeg start_joints{};
};
std::optional<KinematicTrim> trim_to_kinematics(const geometry::Irb4400Model& model, const Isometry3& start,
                                                const Isometry3& end) {
  // Most passes can be driven whole: one straight-path check from the start says so.
  const auto start_joints = model.inverse_nearest(start, seed_joints_for(start.translation()));
  if (start_joints.status == geometry::Irb4400Model::IkStatus::kOk &&
      geometry::plan_linear_path(model, start_joints.joints_deg, end).feasible) {
    return KinematicTrim{0.0, 1.0, start_joints.joints_deg};
  }
  const Vector3 a = start.translation(), b = end.translation();
  const double length = (b - a).norm();
  const int count = std::max(2, static_cast<int>(std::ceil(length / kReachCheckStepMm)) + 1);
  auto pose_at = [&](double t) {
    Isometry3 pose = start;
    pose.translation() = a + t * (b - a);
    return pose;
  };
  // The longest run of reachable samples.
  int best_begin = -1, best_end = -1, run_begin = -1;
  for (int i = 0; i <= count; ++i) {
    bool ok = false;
    if (i < count) {
      const Isometry3 pose = pose_at(double(i) / (count - 1));
      ok = model.inverse_nearest(pose, seed_joints_for(pose.translation())).status ==
           geometry::Irb4400Model::IkStatus::kOk;
    }
    if (ok && run_begin < 0) run_begin = i;
    if (!ok && run_begin >= 0) {
      if (i - run_begin > best_end - best_begin) best_begin = run_begin, best_end = i;
      run_begin = -1;
    }
  }
  if (best_begin < 0 || best_end - best_begin < 2) return std::nullopt;
  KinematicTrim trim;
  trim.t0 = double(best_begin) / (count - 1);
  trim.t1 = double(best_end - 1) / (count - 1);
  const Isometry3 kept_start = pose_at(trim.t0);
  trim.start_joints = model.inverse_nearest(kept_start, seed_joints_for(kept_start.translation())).joints_deg;
  // The straight path from there: cut where the controller would stop (a little before, to be safe).
  const auto path = geometry::plan_linear_path(model, trim.start_joints, pose_at(trim.t1));
  if (!path.feasible) trim.t1 = trim.t0 + (trim.t1 - trim.t0) * std::max(0.0, path.feasible_fraction - 0.02);
  if (!(trim.t1 > trim.t0)) return std::nullopt;
  return trim;
}

struct AnglePlan {
  std::vector<ScanPass> passes;
  std::vector<std::string> notes;
  double intended_mm = 0.0, kept_mm = 0.0;
};

// The passes at one table angle with the laser line at `yaw_deg`.
AnglePlan plan_at_angle(const ScanPlanOptions& options, const MeasuringField& field, const Isometry3& base_from_table,
                        const Isometry3& flange_from_scanner, double angle_deg, double yaw_deg) {
  // The scan frame: base turned by the yaw about z, so that the laser line runs along its x.
  const geometry::Matrix3 base_from_scan = geometry::rotation_about_z(geometry::radians_from_degrees(yaw_deg)).linear();
  // The scanner's orientation over the object: depth (towards the camera) = +z, so the camera looks down;
  // the laser line along the scan frame's x; the sweep along the plane normal, ±y (right-handed).
  // Solve R such that R·width = width and R·depth = depth (both pairs orthonormal).
  const Vector3 width_base = base_from_scan * Vector3::UnitX();
  const Vector3 depth_base = Vector3::UnitZ();
  geometry::Matrix3 from, to;
  from << field.width_direction, field.depth_direction, field.width_direction.cross(field.depth_direction);
  to << width_base, depth_base, width_base.cross(depth_base);
  const geometry::Matrix3 scanner_axes_in_base = to * from.transpose();
  const Vector3 sweep_scan = base_from_scan.transpose() * (scanner_axes_in_base * field.sweep_direction);

  AnglePlan plan;
  const double step_x = field.width_mm * (1.0 - options.overlap);
  const double step_z = field.depth_of_field_mm * (1.0 - options.overlap);
  // The box's corners where the table has turned them to, in the scan frame.
  const Isometry3 base_from_turned_table =
      geometry::base_from_turned_table(base_from_table, geometry::radians_from_degrees(angle_deg));
  Vector3 lo = Vector3::Constant(1e300), hi = Vector3::Constant(-1e300);
  for (int corner = 0; corner < 8; ++corner) {
    const Vector3 p((corner & 1) ? options.box_max_table_mm.x() : options.box_min_table_mm.x(),
                    (corner & 2) ? options.box_max_table_mm.y() : options.box_min_table_mm.y(),
                    (corner & 4) ? options.box_max_table_mm.z() : options.box_min_table_mm.z());
    const Vector3 q = base_from_scan.transpose() * (base_from_turned_table * p);
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
  const int columns = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / step_x)));
  // The first layer covers a depth of field, each further one adds a step.
  const double beyond_first_mm = (hi.z() - lo.z()) - field.depth_of_field_mm;
  const int layers = 1 + std::max(0, static_cast<int>(std::ceil(beyond_first_mm / step_z - 1e-9)));
  for (int layer = 0; layer < layers; ++layer) {
    // The field's centre sits at the layer's height, from the top down.
    const double z = hi.z() - field.depth_of_field_mm / 2.0 - layer * step_z;
    for (int column = 0; column < columns; ++column) {
      const double x = lo.x() + (hi.x() - lo.x()) * (column + 0.5) / columns;
      const double y_start = lo.y() - options.run_in_mm, y_end = hi.y() + options.run_in_mm;
      auto flange_at = [&](double y) {
        const Vector3 field_center_base = base_from_scan * Vector3(x, y, z);
        // base_from_scanner maps the field centre to the target point.
        const Isometry3 base_from_scanner =
            geometry::make_isometry(scanner_axes_in_base, field_center_base - scanner_axes_in_base * field.center_mm);
        return Isometry3(base_from_scanner * flange_from_scanner.inverse());
      };
      // Sweep along +sweep direction: start where the sweep enters the box.
      const bool forward = sweep_scan.y() > 0;
      const Isometry3 start = flange_at(forward ? y_start : y_end);
      const Isometry3 end = flange_at(forward ? y_end : y_start);
      const double length = (end.translation() - start.translation()).norm();
      plan.intended_mm += length;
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
      ScanPass pass;
      pass.table_angle_deg = angle_deg;
      pass.scanner_yaw_deg = yaw_deg;
      pass.start_base_from_flange = start;
      pass.end_base_from_flange = end;
      pass.start_base_from_flange.translation() = start.translation() + t0 * (end.translation() - start.translation());
      pass.end_base_from_flange.translation() = start.translation() + t1 * (end.translation() - start.translation());
      if (options.kinematics) {
        const auto trim =
            trim_to_kinematics(*options.kinematics, pass.start_base_from_flange, pass.end_base_from_flange);
        if (!trim || (trim->t1 - trim->t0) * (t1 - t0) * length < options.min_pass_mm) {
          plan.notes.push_back(label + ": the arm cannot drive it, dropped");
          continue;
        }
        const Vector3 a = pass.start_base_from_flange.translation(), d = pass.end_base_from_flange.translation() - a;
        pass.start_base_from_flange.translation() = a + trim->t0 * d;
        pass.end_base_from_flange.translation() = a + trim->t1 * d;
        pass.start_joints_deg = trim->start_joints;
        const double kept = t0 + (t1 - t0) * trim->t0, kept_end = t0 + (t1 - t0) * trim->t1;
        t0 = kept, t1 = kept_end;
      }
      if (t0 > 0 || t1 < 1) plan.notes.push_back(label + ": trimmed to the robot's reach");
      pass.speed_mm_s = options.speed_mm_s;
      pass.label = label;
      plan.kept_mm += (t1 - t0) * length;
      plan.passes.push_back(pass);
    }
  }
  return plan;
}

// The yaw that lays the line across the turned box's longer horizontal side.
double yaw_across_longer_side(const ScanPlanOptions& options, const Isometry3& base_from_table, double angle_deg) {
  const Vector3 size = options.box_max_table_mm - options.box_min_table_mm;
  const Isometry3 base_from_turned_table =
      geometry::base_from_turned_table(base_from_table, geometry::radians_from_degrees(angle_deg));
  // The longer side's direction in base (projected onto the horizontal).
  const Vector3 long_side =
      base_from_turned_table.linear() * (size.x() >= size.y() ? Vector3::UnitX() : Vector3::UnitY());
  // The line across it: 90° on.
  return geometry::degrees_from_radians(std::atan2(long_side.y(), long_side.x())) + 90.0;
}

}  // namespace

ScanPlan plan_scan(const ScanPlanOptions& options, const MeasuringField& field, const Isometry3& base_from_table,
                   const Isometry3& flange_from_scanner) {
  options.Check();
  ScanPlan plan;
  double intended_mm = 0.0, kept_mm = 0.0;
  for (std::size_t a = 0; a < options.table_angles_deg.size(); ++a) {
    const double angle_deg = options.table_angles_deg[a];
    AnglePlan best;
    if (!options.scanner_yaws_deg.empty()) {
      const double yaw = options.scanner_yaws_deg[options.scanner_yaws_deg.size() == 1 ? 0 : a];
      best = plan_at_angle(options, field, base_from_table, flange_from_scanner, angle_deg, yaw);
    } else {
      const double yaw = yaw_across_longer_side(options, base_from_table, angle_deg);
      best = plan_at_angle(options, field, base_from_table, flange_from_scanner, angle_deg, yaw);
      AnglePlan opposite = plan_at_angle(options, field, base_from_table, flange_from_scanner, angle_deg,
                                         std::remainder(yaw + 180.0, 360.0));
      if (opposite.kept_mm > best.kept_mm) best = std::move(opposite);
    }
    intended_mm += best.intended_mm;
    kept_mm += best.kept_mm;
    for (auto& pass : best.passes) plan.passes.push_back(std::move(pass));
    for (auto& note : best.notes) plan.notes.push_back(std::move(note));
  }
  plan.kept_length_fraction = intended_mm > 0 ? kept_mm / intended_mm : 0.0;
  return plan;
}

}  // namespace scancell::scan
