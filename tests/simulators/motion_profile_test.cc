#include "simulators/motion_profile.h"

#include <gtest/gtest.h>

#include <cmath>

namespace scancell::simulators {
namespace {

TEST(TrapezoidProfile, CruisesAtTheCommandedSpeed) {
  const TrapezoidProfile profile(100.0, 50.0, 500.0, 500.0);
  EXPECT_NEAR(profile.duration_s(), 100.0 / 50.0 + 50.0 / 500.0, 1e-12);
  EXPECT_NEAR(profile.speed_at(1.0), 50.0, 1e-12);
  EXPECT_NEAR(profile.position_at(0.05), 0.5 * 500 * 0.05 * 0.05, 1e-12);
  EXPECT_DOUBLE_EQ(profile.position_at(10.0), 100.0);
}

TEST(TrapezoidProfile, ShortMoveIsATriangle) {
  const TrapezoidProfile profile(1.0, 1000.0, 100.0, 100.0);
  EXPECT_NEAR(profile.duration_s(), 2.0 * std::sqrt(1.0 / 100.0), 1e-12);
  EXPECT_NEAR(profile.position_at(profile.duration_s() / 2), 0.5, 1e-12);
}

TEST(TrapezoidProfile, StopDeceleratesToRest) {
  TrapezoidProfile profile(100.0, 50.0, 500.0, 250.0);
  profile.stop_at(1.0);
  EXPECT_TRUE(profile.stopped());
  const double at_stop = 0.5 * 500 * 0.1 * 0.1 + 50 * 0.9;
  EXPECT_NEAR(profile.end_position(), at_stop + 50.0 * 50.0 / 500.0, 1e-9);
  EXPECT_NEAR(profile.duration_s(), 1.0 + 50.0 / 250.0, 1e-12);
  EXPECT_NEAR(profile.position_at(100.0), profile.end_position(), 1e-12);
}

TEST(TrapezoidProfile, RefusesBadArguments) {
  EXPECT_THROW(TrapezoidProfile(-1, 1, 1, 1), std::invalid_argument);
  EXPECT_THROW(TrapezoidProfile(1, 0, 1, 1), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::simulators
