#pragma once
// ABB IRB 4400/60 kinematics (abb-link.md), shared by the simulated controller and the daemon's motion
// planning: the standard DH table, the
// controller's joint convention (J3 measured against the horizontal through the J2/J3 parallel linkage, so
// the serial θ3 = J3 − J2), the joint limits, forward kinematics and the analytic inverse kinematics of a
// spherical wrist (up to 8 solutions, the nearest one within limits chosen).

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "geometry/dh_chain.h"
#include "geometry/rigid_transform.h"

namespace scancell::geometry {

// Controller joints J1..J6 in degrees.
using JointsDeg = std::array<double, 6>;

struct JointLimit {
  double min_deg = 0.0;
  double max_deg = 0.0;
};

// The IRB 4400 DH table and limits; a static kinematic error (the true robot differs from the controller's
// nominal model) is a perturbed copy of the table.
struct Irb4400Model {
  std::array<DhLink, 6> links{};
  std::array<JointLimit, 6> limits{};

  // abb-link.md: 1 (680, 200, −90°, 0); 2 (0, 890, 0, −90°); 3 (0, 150, −90°, 0); 4 (880, 0, +90°, 0);
  // 5 (0, 0, −90°, 0); 6 (140, 0, 0, 180°). Limits J1 ±165°, J2 −70…+96°, J3 −60…+65°, J4 ±200°,
  // J5 ±120°, J6 ±400°.
  static Irb4400Model nominal();

  // base_from_flange (tool0 in wobj0) for controller joints.
  Isometry3 forward(const JointsDeg& joints_deg) const;

  // Why the joints break a limit ("J3 70.0° outside -60…65°"), or empty when they are within limits.
  std::string check_limits(const JointsDeg& joints_deg) const;
  bool within_limits(const JointsDeg& joints_deg) const;  // the same test without the message (fast)

  // Every inverse-kinematics solution for the flange pose, ignoring limits, with J4 and J6 taken in
  // (−180°, 180°]. Empty when the wrist centre is out of reach. Only valid for the nominal geometry (a
  // spherical wrist with d2 = d3 = 0): a perturbed table is used for forward kinematics only.
  std::vector<JointsDeg> inverse_all(const Isometry3& base_from_flange) const;

  enum class IkStatus { kOk, kUnreachable, kOutsideLimits };
  struct IkResult {
    IkStatus status = IkStatus::kUnreachable;
    JointsDeg joints_deg{};
  };
  // The solution within limits nearest to `near_deg` (J4 and J6 also tried ±360° within their ranges).
  // kUnreachable: no solution at all; kOutsideLimits: solutions exist but all break a limit.
  IkResult inverse_nearest(const Isometry3& base_from_flange, const JointsDeg& near_deg) const;
};

// A straight flange path (position and orientation interpolated together, as a MoveL) checked the way a
// controller plans it: joints solved at small steps, each step continuing from the last. It fails where no
// solution is within limits or the joints jump (a wrist singularity or a configuration change on the way).
struct LinearPathOptions {
  double step_mm = 5.0;               // path length between checked points
  double max_joint_step_deg = 5.0;    // a larger jump between two checked points is a discontinuity
  double rotation_length_mm = 300.0;  // path length one radian of reorientation counts for
  int max_points = 20000;
};
struct LinearPathPlan {
  bool feasible = false;
  // The fraction of the path that can be driven (1 when feasible).
  double feasible_fraction = 0.0;
  // How many evenly spaced points the whole path is checked at (the first is the start).
  int point_count = 0;
  // Joints at each checked point, from `from_joints_deg` (index 0) to the last drivable point.
  std::vector<JointsDeg> path_joints_deg;
  // Why it fails ("J5 near 0° (wrist singularity) at 43 % of the path"); empty when feasible.
  std::string failure;
};
LinearPathPlan plan_linear_path(const Irb4400Model& model, const JointsDeg& from_joints_deg,
                                const Isometry3& to_base_from_flange, const LinearPathOptions& options = {});

}  // namespace scancell::geometry
