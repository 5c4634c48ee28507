#include "geometry/irb4400_kinematics.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "geometry/pose_interpolation.h"

namespace scancell::geometry {

Irb4400Model Irb4400Model::nominal() {
  const double deg = kPi / 180.0;
  Irb4400Model model;
  model.links = {DhLink{680, 200, -90 * deg, 0}, DhLink{0, 890, 0, -90 * deg}, DhLink{0, 150, -90 * deg, 0},
                 DhLink{880, 0, 90 * deg, 0},    DhLink{0, 0, -90 * deg, 0},   DhLink{140, 0, 0, 180 * deg}};
  model.limits = {JointLimit{-165, 165}, JointLimit{-70, 96},   JointLimit{-60, 65},
                  JointLimit{-200, 200}, JointLimit{-120, 120}, JointLimit{-400, 400}};
  return model;
}

namespace {

std::array<double, 6> serial_from_controller(const JointsDeg& joints_deg) {
  std::array<double, 6> serial{};
  for (int i = 0; i < 6; ++i) serial[i] = radians_from_degrees(joints_deg[i]);
  serial[2] = radians_from_degrees(joints_deg[2] - joints_deg[1]);
  return serial;
}

JointsDeg controller_from_serial(const std::array<double, 6>& serial_rad) {
  JointsDeg joints{};
  for (int i = 0; i < 6; ++i) joints[i] = degrees_from_radians(serial_rad[i]);
  joints[2] = degrees_from_radians(serial_rad[2] + serial_rad[1]);
  return joints;
}

double wrap_pi(double angle_rad) { return std::remainder(angle_rad, 2.0 * kPi); }

}  // namespace

Isometry3 Irb4400Model::forward(const JointsDeg& joints_deg) const {
  const auto serial = serial_from_controller(joints_deg);
  return forward_kinematics(links, serial);
}

bool Irb4400Model::within_limits(const JointsDeg& joints_deg) const {
  for (int i = 0; i < 6; ++i) {
    if (!(joints_deg[i] >= limits[i].min_deg && joints_deg[i] <= limits[i].max_deg)) return false;
  }
  return true;
}

std::string Irb4400Model::check_limits(const JointsDeg& joints_deg) const {
  for (int i = 0; i < 6; ++i) {
    if (!(joints_deg[i] >= limits[i].min_deg && joints_deg[i] <= limits[i].max_deg)) {
      char text[96];
      std::snprintf(text, sizeof text, "J%d %.3f° outside %.0f…%.0f°", i + 1, joints_deg[i], limits[i].min_deg,
                    limits[i].max_deg);
      return text;
    }
  }
  return {};
}

std::vector<JointsDeg> Irb4400Model::inverse_all(const Isometry3& base_from_flange) const {
  // Wrist centre: the flange origin moved back along the flange z axis by d6 (frame 6's z is frame 5's z).
  const double d1 = links[0].d_mm, a1 = links[0].a_mm, a2 = links[1].a_mm, a3 = links[2].a_mm;
  const double d4 = links[3].d_mm, d6 = links[5].d_mm;
  const Matrix3 rotation = base_from_flange.linear();
  const Vector3 wrist = base_from_flange.translation() - d6 * rotation.col(2);

  // In frame 1's x–y plane the wrist centre is 890·u(θ2') + L·u(θ2' + θ3 + φ), with θ2' = θ2 − 90°
  // (link 2's offset), L = |(a3, d4)| and φ = atan2(d4, a3).
  const double elbow_length = std::hypot(a3, d4);
  const double elbow_phase = std::atan2(d4, a3);
  const double radial = std::hypot(wrist.x(), wrist.y());
  std::vector<JointsDeg> solutions;
  for (int shoulder = 0; shoulder < 2; ++shoulder) {
    if (radial < 1e-9 && shoulder == 1) break;  // on the J1 axis: one θ1 (any) is as good as the other
    const double theta1 = shoulder == 0 ? std::atan2(wrist.y(), wrist.x()) : std::atan2(wrist.y(), wrist.x()) + kPi;
    const double signed_radial = shoulder == 0 ? radial : -radial;
    const double x1 = signed_radial - a1;  // frame 1 x: radial, away from J1
    const double y1 = d1 - wrist.z();      // frame 1 y points down (α1 = −90°)
    const double distance_sq = x1 * x1 + y1 * y1;
    const double cos_elbow = (distance_sq - a2 * a2 - elbow_length * elbow_length) / (2.0 * a2 * elbow_length);
    if (cos_elbow < -1.0 - 1e-12 || cos_elbow > 1.0 + 1e-12) continue;
    const double elbow_base = std::acos(std::clamp(cos_elbow, -1.0, 1.0));
    for (int elbow = 0; elbow < 2; ++elbow) {
      const double beta = elbow == 0 ? elbow_base : -elbow_base;  // θ3 + φ
      const double theta3 = beta - elbow_phase;
      const double theta2_link =
          std::atan2(y1, x1) - std::atan2(elbow_length * std::sin(beta), a2 + elbow_length * std::cos(beta));
      const double theta2 = theta2_link - links[1].theta_offset_rad;
      // Wrist: base_from_3 from the first three joints, then R_3_6 = Rz(θ4)·Ry(−θ5)·Rz(θ6 + 180°), since
      // Rx(90°)·Rz(θ5)·Rx(−90°) is a rotation by θ5 about −y.
      const std::array<DhLink, 3> arm{links[0], links[1], links[2]};
      const std::array<double, 3> arm_joints{theta1, theta2, theta3};
      const Matrix3 r36 = forward_kinematics(arm, arm_joints).linear().transpose() * rotation;
      const double sin_b = std::hypot(r36(0, 2), r36(1, 2));
      for (int wrist_flip = 0; wrist_flip < 2; ++wrist_flip) {
        double a, b, c;
        if (sin_b < 1e-9) {
          // Singular wrist (θ5 = 0): only θ4 + θ6 is determined; take θ4 = 0.
          a = 0.0;
          b = r36(2, 2) > 0 ? 0.0 : kPi;
          c = std::atan2(r36(1, 0), r36(0, 0));
          if (wrist_flip == 1) break;
        } else {
          b = std::atan2(sin_b, r36(2, 2));
          a = std::atan2(r36(1, 2), r36(0, 2));
          c = std::atan2(r36(2, 1), -r36(2, 0));
          if (wrist_flip == 1) {
            b = -b;
            a += kPi;
            c += kPi;
          }
        }
        const std::array<double, 6> serial{wrap_pi(theta1), wrap_pi(theta2), wrap_pi(theta3),
                                           wrap_pi(a),      wrap_pi(-b),     wrap_pi(c - links[5].theta_offset_rad)};
        JointsDeg joints = controller_from_serial(serial);
        joints[2] = degrees_from_radians(wrap_pi(radians_from_degrees(joints[2])));
        solutions.push_back(joints);
      }
    }
  }
  return solutions;
}

Irb4400Model::IkResult Irb4400Model::inverse_nearest(const Isometry3& base_from_flange,
                                                     const JointsDeg& near_deg) const {
  const std::vector<JointsDeg> solutions = inverse_all(base_from_flange);
  IkResult result;
  if (solutions.empty()) return result;
  result.status = IkStatus::kOutsideLimits;
  double best_distance = std::numeric_limits<double>::infinity();
  for (const JointsDeg& solution : solutions) {
    // J4 (±200°) and J6 (±400°) reach the same place a turn further round: try every turn in range.
    for (int turn4 = -1; turn4 <= 1; ++turn4) {
      for (int turn6 = -2; turn6 <= 2; ++turn6) {
        JointsDeg candidate = solution;
        candidate[3] += 360.0 * turn4;
        candidate[5] += 360.0 * turn6;
        if (!within_limits(candidate)) continue;
        double distance = 0.0;
        for (int i = 0; i < 6; ++i) distance += (candidate[i] - near_deg[i]) * (candidate[i] - near_deg[i]);
        if (distance < best_distance) {
          best_distance = distance;
          result.status = IkStatus::kOk;
          result.joints_deg = candidate;
        }
      }
    }
  }
  return result;
}

LinearPathPlan plan_linear_path(const Irb4400Model& model, const JointsDeg& from_joints_deg,
                                const Isometry3& to_base_from_flange, const LinearPathOptions& options) {
  const Isometry3 from_pose = model.forward(from_joints_deg);
  const double length_mm = (to_base_from_flange.translation() - from_pose.translation()).norm();
  const double angle_rad = Eigen::AngleAxisd(from_pose.linear().transpose() * to_base_from_flange.linear()).angle();
  const double equivalent_mm = std::max(length_mm, angle_rad * options.rotation_length_mm);
  const int count =
      std::clamp(static_cast<int>(std::ceil(equivalent_mm / options.step_mm)) + 1, 2, std::max(2, options.max_points));
  LinearPathPlan plan;
  plan.point_count = count;
  plan.path_joints_deg.reserve(count);
  plan.path_joints_deg.push_back(from_joints_deg);
  for (int i = 1; i < count; ++i) {
    const double fraction = static_cast<double>(i) / (count - 1);
    const JointsDeg& last = plan.path_joints_deg.back();
    const auto ik = model.inverse_nearest(interpolate_pose(from_pose, to_base_from_flange, fraction), last);
    std::string failure;
    if (ik.status == Irb4400Model::IkStatus::kUnreachable) {
      failure = "out of reach";
    } else if (ik.status == Irb4400Model::IkStatus::kOutsideLimits) {
      failure = "outside the joint limits";
    } else {
      for (int j = 0; j < 6 && failure.empty(); ++j) {
        if (std::abs(ik.joints_deg[j] - last[j]) > options.max_joint_step_deg) {
          char text[96];
          std::snprintf(text, sizeof text, "J%d jumps %.1f° (singularity or configuration change)", j + 1,
                        ik.joints_deg[j] - last[j]);
          failure = text;
        }
      }
    }
    if (!failure.empty()) {
      plan.feasible_fraction = static_cast<double>(i - 1) / (count - 1);
      char where[48];
      std::snprintf(where, sizeof where, " at %.0f %% of the path", 100.0 * fraction);
      plan.failure = failure + where;
      return plan;
    }
    plan.path_joints_deg.push_back(ik.joints_deg);
  }
  plan.feasible = true;
  plan.feasible_fraction = 1.0;
  return plan;
}

}  // namespace scancell::geometry
