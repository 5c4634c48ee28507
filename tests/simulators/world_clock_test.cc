#include "simulators/world_clock.h"

#include <gtest/gtest.h>

#include <thread>

namespace scancell::simulators {
namespace {

TEST(WorldClock, ManualClockMovesOnlyWhenAdvanced) {
  WorldClock clock = WorldClock::manual();
  EXPECT_EQ(clock.now_s(), 0.0);
  clock.advance(1.5);
  EXPECT_DOUBLE_EQ(clock.now_s(), 1.5);
  EXPECT_THROW(clock.advance(-1), std::invalid_argument);
}

TEST(WorldClock, ScaledClockRunsFasterThanTheWall) {
  const WorldClock clock(10.0);
  const double before = clock.now_s();
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const double elapsed = clock.now_s() - before;
  EXPECT_GE(elapsed, 0.5);
  EXPECT_LT(elapsed, 5.0);  // generous: a loaded machine may sleep long, but not 500 ms
  EXPECT_EQ(clock.wall_from_world(1.0), std::chrono::milliseconds(100));
}

TEST(WorldClock, RefusesABadScale) {
  EXPECT_THROW(WorldClock(0.0), std::invalid_argument);
  EXPECT_THROW(WorldClock(-1.0), std::invalid_argument);
  WorldClock real(1.0);
  EXPECT_THROW(real.advance(1.0), std::logic_error);
}

}  // namespace
}  // namespace scancell::simulators
