#include "jobs/safety_limits.h"

#include <gtest/gtest.h>

#include "jobs/job_runner.h"

namespace scancell::jobs {
namespace {

TEST(SafetyLimits, RefusesTargetsOutsideTheBoxAndSpeedsAboveTheLimits) {
  SafetyLimits limits = parse_safety_limits(
      {{"workspace_min_mm", {0, -500, 200}}, {"workspace_max_mm", {1500, 500, 1800}}, {"max_linear_speed_mm_s", 100}});
  EXPECT_NO_THROW(limits.check_linear_move({1000, 0, 1000}, {1200, 100, 900}, 50, "pass 1"));
  try {
    limits.check_linear_move({1000, 0, 1000}, {1600, 0, 1000}, 50, "pass 2");
    FAIL();
  } catch (const UnsafeMotion& error) {
    EXPECT_NE(std::string(error.what()).find("pass 2 (end)"), std::string::npos) << error.what();
  }
  EXPECT_THROW(limits.check_linear_move({1000, 0, 1000}, {1100, 0, 1000}, 150, "fast"), UnsafeMotion);
  EXPECT_THROW(limits.check_linear_move({1000, 0, 1000}, {1100, 0, 1000}, 0, "zero"), UnsafeMotion);
  EXPECT_THROW(limits.check_flange_position({NAN, 0, 1000}, "nan"), UnsafeMotion);
  EXPECT_THROW(limits.check_table_move(400, 10, "table"), UnsafeMotion);
  EXPECT_NO_THROW(limits.check_table_move(-360, 10, "table"));
  EXPECT_THROW(limits.check_stage_move(60, 1, "stage"), UnsafeMotion);
  EXPECT_THROW(limits.check_joint_speed(50, "joints"), UnsafeMotion);
}

TEST(SafetyLimits, BadConfigIsRefusedWithTheKey) {
  EXPECT_THROW(parse_safety_limits({{"workspace_min_mm", {0, 0}}}), std::invalid_argument);
  EXPECT_THROW(parse_safety_limits({{"max_linear_speed_mm_s", "fast"}}), std::invalid_argument);
  EXPECT_THROW(parse_safety_limits({{"max_linear_speed_mm_s", -1}}), std::invalid_argument);
  EXPECT_THROW(parse_safety_limits({{"table_min_deg", 10}, {"table_max_deg", 0}}), std::invalid_argument);
  EXPECT_THROW(parse_safety_limits({{"workspace_box", 1}}), std::invalid_argument);
  EXPECT_EQ(to_json(parse_safety_limits(nlohmann::json::object())), to_json(SafetyLimits{}));
}

}  // namespace
}  // namespace scancell::jobs
