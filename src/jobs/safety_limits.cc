#include "jobs/safety_limits.h"

#include <array>
#include <cmath>
#include <limits>
#include <set>
#include <sstream>

#include "base/settings_reader.h"
#include "jobs/job_runner.h"

namespace scancell::jobs {
namespace {

std::string format_mm(const geometry::Vector3& v) {
  std::ostringstream text;
  text.precision(1);
  text << std::fixed << "(" << v.x() << ", " << v.y() << ", " << v.z() << ") mm";
  return text.str();
}

std::string number(double value) {
  std::ostringstream text;
  text << value;
  return text.str();
}

}  // namespace

std::string SafetyLimits::Check() const {
  for (int i = 0; i < 3; ++i) {
    if (!(workspace_min_mm[i] < workspace_max_mm[i]))
      return "safety.workspace_min_mm: must be below safety.workspace_max_mm on every axis";
  }
  if (!(max_linear_speed_mm_s > 0)) return "safety.max_linear_speed_mm_s: must be positive";
  if (!(max_joint_speed_percent > 0 && max_joint_speed_percent <= 100)) {
    return "safety.max_joint_speed_percent: must be in (0, 100]";
  }
  if (!(table_min_deg < table_max_deg)) return "safety.table_min_deg: must be below safety.table_max_deg";
  if (!(max_table_speed_deg_s > 0)) return "safety.max_table_speed_deg_s: must be positive";
  if (!(stage_min_mm < stage_max_mm)) return "safety.stage_min_mm: must be below safety.stage_max_mm";
  if (!(max_stage_speed_mm_s > 0)) return "safety.max_stage_speed_mm_s: must be positive";
  return {};
}

void SafetyLimits::check_flange_position(const geometry::Vector3& p, const std::string& what) const {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(p[i]) || p[i] < workspace_min_mm[i] || p[i] > workspace_max_mm[i]) {
      throw UnsafeMotion(what + ": flange position " + format_mm(p) + " is outside the workspace box " +
                         format_mm(workspace_min_mm) + " … " + format_mm(workspace_max_mm));
    }
  }
}

void SafetyLimits::check_linear_move(const geometry::Vector3& from_mm, const geometry::Vector3& to_mm,
                                     double speed_mm_s, const std::string& what) const {
  check_flange_position(from_mm, what + " (start)");
  check_flange_position(to_mm, what + " (end)");
  if (!(speed_mm_s > 0) || speed_mm_s > max_linear_speed_mm_s) {
    throw UnsafeMotion(what + ": speed " + number(speed_mm_s) + " mm/s is outside (0, " +
                       number(max_linear_speed_mm_s) + "] mm/s");
  }
}

void SafetyLimits::check_joint_speed(double speed_percent, const std::string& what) const {
  if (!(speed_percent > 0) || speed_percent > max_joint_speed_percent) {
    throw UnsafeMotion(what + ": joint speed " + number(speed_percent) + " % is outside (0, " +
                       number(max_joint_speed_percent) + "] %");
  }
}

void SafetyLimits::check_table_move(double angle_deg, double speed_deg_s, const std::string& what) const {
  if (!std::isfinite(angle_deg) || angle_deg < table_min_deg || angle_deg > table_max_deg) {
    throw UnsafeMotion(what + ": table angle " + number(angle_deg) + "° is outside [" + number(table_min_deg) + ", " +
                       number(table_max_deg) + "]°");
  }
  if (!(speed_deg_s > 0) || speed_deg_s > max_table_speed_deg_s) {
    throw UnsafeMotion(what + ": table speed " + number(speed_deg_s) + " °/s is outside (0, " +
                       number(max_table_speed_deg_s) + "] °/s");
  }
}

void SafetyLimits::check_stage_move(double position_mm, double speed_mm_s, const std::string& what) const {
  if (!std::isfinite(position_mm) || position_mm < stage_min_mm || position_mm > stage_max_mm) {
    throw UnsafeMotion(what + ": stage position " + number(position_mm) + " mm is outside [" + number(stage_min_mm) +
                       ", " + number(stage_max_mm) + "] mm");
  }
  if (!(speed_mm_s > 0) || speed_mm_s > max_stage_speed_mm_s) {
    throw UnsafeMotion(what + ": stage speed " + number(speed_mm_s) + " mm/s is outside (0, " +
                       number(max_stage_speed_mm_s) + "] mm/s");
  }
}

SafetyLimits parse_safety_limits(const nlohmann::json& safety) {
  SafetyLimits limits;
  base::SettingsReader reader(safety, "safety");
  constexpr base::NumberRange kAnyFinite{std::numeric_limits<double>::lowest(), std::numeric_limits<double>::max()};
  auto read_vector = [&](const char* key, geometry::Vector3& out) {
    std::array<double, 3> value{out.x(), out.y(), out.z()};
    reader.vector3(key, value);
    out = {value[0], value[1], value[2]};
  };
  read_vector("workspace_min_mm", limits.workspace_min_mm);
  read_vector("workspace_max_mm", limits.workspace_max_mm);
  reader.number("max_linear_speed_mm_s", limits.max_linear_speed_mm_s, kAnyFinite, "mm/s");
  reader.number("max_joint_speed_percent", limits.max_joint_speed_percent, kAnyFinite, "%");
  reader.number("table_min_deg", limits.table_min_deg, kAnyFinite, "°");
  reader.number("table_max_deg", limits.table_max_deg, kAnyFinite, "°");
  reader.number("max_table_speed_deg_s", limits.max_table_speed_deg_s, kAnyFinite, "°/s");
  reader.number("stage_min_mm", limits.stage_min_mm, kAnyFinite, "mm");
  reader.number("stage_max_mm", limits.stage_max_mm, kAnyFinite, "mm");
  reader.number("max_stage_speed_mm_s", limits.max_stage_speed_mm_s, kAnyFinite, "mm/s");
  reader.refuse_unknown();
  if (const std::string problem = limits.Check(); !problem.empty()) throw std::invalid_argument(problem);
  return limits;
}

nlohmann::json to_json(const SafetyLimits& limits) {
  auto vector = [](const geometry::Vector3& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); };
  return {{"workspace_min_mm", vector(limits.workspace_min_mm)},
          {"workspace_max_mm", vector(limits.workspace_max_mm)},
          {"max_linear_speed_mm_s", limits.max_linear_speed_mm_s},
          {"max_joint_speed_percent", limits.max_joint_speed_percent},
          {"table_min_deg", limits.table_min_deg},
          {"table_max_deg", limits.table_max_deg},
          {"max_table_speed_deg_s", limits.max_table_speed_deg_s},
          {"stage_min_mm", limits.stage_min_mm},
          {"stage_max_mm", limits.stage_max_mm},
          {"max_stage_speed_mm_s", limits.max_stage_speed_mm_s}};
}

}  // namespace scancell::jobs
