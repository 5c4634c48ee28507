#pragma once
// The cell's own safety limits (issue 7): every target of a plan is checked here before anything moves.
// The robot controller's limits are a second line of defence, never the first (abb-link.md).

#include <string>

#include <nlohmann/json.hpp>

#include "geometry/rigid_transform.h"

namespace scancell::jobs {

struct SafetyLimits {
  // The box the flange must stay in, in the robot base frame (mm). A straight path between two points in
  // the box stays in it (the box is convex), so checking a linear move's ends is enough.
  geometry::Vector3 workspace_min_mm{-2000.0, -2000.0, 0.0};
  geometry::Vector3 workspace_max_mm{2000.0, 2000.0, 2200.0};
  double max_linear_speed_mm_s = 250.0;
  double max_joint_speed_percent = 25.0;
  // The turntable's range (angles do not wrap: cables) and speed.
  double table_min_deg = -370.0;
  double table_max_deg = 370.0;
  double max_table_speed_deg_s = 30.0;
  // The calibration stage's travel and speed.
  double stage_min_mm = 0.0;
  double stage_max_mm = 50.0;
  double max_stage_speed_mm_s = 10.0;

  // Empty when consistent, else what is wrong.
  std::string Check() const;

  // Each throws UnsafeMotion naming the value and the limit it breaks.
  void check_flange_position(const geometry::Vector3& position_mm, const std::string& what) const;
  void check_linear_move(const geometry::Vector3& from_mm, const geometry::Vector3& to_mm, double speed_mm_s,
                         const std::string& what) const;
  void check_joint_speed(double speed_percent, const std::string& what) const;
  void check_table_move(double angle_deg, double speed_deg_s, const std::string& what) const;
  void check_stage_move(double position_mm, double speed_mm_s, const std::string& what) const;
};

// From the config's "safety" object; every key optional (defaults above). Throws std::invalid_argument
// naming the key.
SafetyLimits parse_safety_limits(const nlohmann::json& safety);
nlohmann::json to_json(const SafetyLimits& limits);

}  // namespace scancell::jobs
