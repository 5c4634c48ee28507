#include "simulators/simulated_axis.h"

#include <gtest/gtest.h>

#include <cmath>

namespace scancell::simulators {
namespace {

void write32(SimulatedAxis& axis, std::uint16_t address, std::int32_t value, double t) {
  const auto bits = static_cast<std::uint32_t>(value);
  ASSERT_EQ(axis.write_register(address, static_cast<std::uint16_t>(bits >> 16), t), 0);
  ASSERT_EQ(axis.write_register(address + 1, static_cast<std::uint16_t>(bits & 0xFFFF), t), 0);
}

std::int32_t read32(SimulatedAxis& axis, std::uint16_t address, double t) {
  const std::uint32_t high = *axis.read_register(address, t);
  const std::uint32_t low = *axis.read_register(address + 1, t);
  return static_cast<std::int32_t>((high << 16) | low);
}

// An absolute move of 10000 pulses at 600 rpm (100 000 pulses/s) with 100 ms per 1000 rpm ramps.
void command_move(SimulatedAxis& axis, std::int32_t target, double t) {
  const AxisRegisterMap& map = axis.register_map();
  ASSERT_EQ(axis.write_register(map.pr0_mode, 0x01, t), 0);
  write32(axis, map.pr0_target, target, t);
  ASSERT_EQ(axis.write_register(map.pr0_velocity_rpm, 600, t), 0);
  ASSERT_EQ(axis.write_register(map.pr0_acceleration, 100, t), 0);
  ASSERT_EQ(axis.write_register(map.pr0_deceleration, 100, t), 0);
  ASSERT_EQ(axis.write_register(map.command, 0x10, t), 0);
}

TEST(SimulatedAxis, PowersOnDoneAndHomedWithItsPulsesPerRevolution) {
  SimulatedAxis axis(AxisOptions{});
  EXPECT_EQ(read32(axis, 0x0000, 0.0), 10000);
  const std::uint16_t status = *axis.read_register(0x1003, 0.0);
  EXPECT_TRUE(status & kAxisStatusDone);
  EXPECT_TRUE(status & kAxisStatusHomed);
  EXPECT_TRUE(status & kAxisStatusEnabled);
  EXPECT_FALSE(status & kAxisStatusRunning);
  EXPECT_FALSE(axis.read_register(0x5555, 0.0).has_value());
  EXPECT_EQ(axis.write_register(0x1014, 1, 0.0), kModbusIllegalDataAddress);
}

// The trapezoid's timing, without the start latency (tested on its own below).
AxisOptions without_start_latency() {
  AxisOptions options;
  options.start_latency_s = 0.0;
  return options;
}

TEST(SimulatedAxis, AbsoluteMoveFollowsTheTrapezoid) {
  SimulatedAxis axis(without_start_latency());
  command_move(axis, 20000, 0.0);
  // 600 rpm = 100 000 pulses/s, ramp 60 ms to 600 rpm: 0.2 s cruise-equivalent + 0.06 s.
  const double end_s = 20000.0 / 100000.0 + 0.06;
  const std::uint16_t moving = *axis.read_register(0x1003, 0.1);
  EXPECT_TRUE(moving & kAxisStatusRunning);
  EXPECT_FALSE(moving & kAxisStatusDone);
  EXPECT_NEAR(axis.feedback_pulses(0.1), 100000.0 * (0.1 - 0.03), 1e-6);
  EXPECT_EQ(read32(axis, 0x1014, end_s + 1e-6), 20000);
  const std::uint16_t done = *axis.read_register(0x1003, end_s + 1e-6);
  EXPECT_TRUE(done & kAxisStatusDone);
  EXPECT_FALSE(done & kAxisStatusRunning);
  // Negative targets are signed 32-bit values.
  command_move(axis, -5000, 1.0);
  EXPECT_EQ(read32(axis, 0x1014, 3.0), -5000);
}

TEST(SimulatedAxis, QuickStopDeceleratesAndSetsDone) {
  SimulatedAxis axis(AxisOptions{});
  command_move(axis, 1000000, 0.0);
  ASSERT_EQ(axis.write_register(0x6002, 0x40, 0.5), 0);
  const double at_stop = axis.feedback_pulses(0.5);
  const double later = axis.feedback_pulses(1.0);
  // 100 000 pulses/s stopping at 20 ms per 1000 rpm: 12 ms, 600 pulses.
  EXPECT_NEAR(later - at_stop, 100000.0 * 0.012 / 2.0, 1.0);
  EXPECT_TRUE(*axis.read_register(0x1003, 1.0) & kAxisStatusDone);
}

TEST(SimulatedAxis, AlarmStopsClearsHomedAndIsClearedByTheControlWord) {
  SimulatedAxis axis(AxisOptions{});
  command_move(axis, 1000000, 0.0);
  axis.raise_alarm(0x01, 0.2);
  const double stopped_at = axis.feedback_pulses(0.2);
  EXPECT_DOUBLE_EQ(axis.feedback_pulses(1.0), stopped_at);
  EXPECT_EQ(*axis.read_register(0x2203, 1.0), 0x01);
  std::uint16_t status = *axis.read_register(0x1003, 1.0);
  EXPECT_TRUE(status & kAxisStatusFault);
  EXPECT_FALSE(status & kAxisStatusHomed);
  ASSERT_EQ(axis.write_register(0x1801, 0x1111, 1.1), 0);
  status = *axis.read_register(0x1003, 1.1);
  EXPECT_FALSE(status & kAxisStatusFault);
  EXPECT_FALSE(status & kAxisStatusHomed);
  EXPECT_EQ(*axis.read_register(0x2203, 1.1), 0);
}

// Issue 15: between the trigger and the first step the drive shows its old state — done, not running, at
// the old position: the stale-done race of modbus-axis.md. Then the same trapezoid, shifted by the latency.
TEST(SimulatedAxis, TheStartLatencyShowsTheOldDoneUntilTheFirstStep) {
  AxisOptions options;
  options.start_latency_s = 0.05;
  SimulatedAxis axis(options);
  command_move(axis, 20000, 1.0);
  const std::uint16_t pending = *axis.read_register(0x1003, 1.04);
  EXPECT_TRUE(pending & kAxisStatusDone);
  EXPECT_FALSE(pending & kAxisStatusRunning);
  EXPECT_EQ(read32(axis, 0x1014, 1.04), 0);
  const std::uint16_t moving = *axis.read_register(0x1003, 1.06);
  EXPECT_TRUE(moving & kAxisStatusRunning);
  EXPECT_FALSE(moving & kAxisStatusDone);
  EXPECT_NEAR(axis.feedback_pulses(1.05 + 0.1), 100000.0 * (0.1 - 0.03), 1e-6);
  EXPECT_EQ(read32(axis, 0x1014, 1.05 + 0.26 + 1e-6), 20000);
  // A quick stop before the first step: the motor never moves.
  command_move(axis, 0, 2.0);
  ASSERT_EQ(axis.write_register(0x6002, 0x40, 2.01), 0);
  EXPECT_EQ(read32(axis, 0x1014, 3.0), 20000);
  EXPECT_TRUE(*axis.read_register(0x1003, 3.0) & kAxisStatusDone);
}

// Issue 15: a power cycle restarts an incremental drive's count at 0 where it stands, not homed; a drive
// homed at power-on (absolute encoder) keeps its zero.
TEST(SimulatedAxis, PowerCycleRestartsTheCountUnlessHomedAtPowerOn) {
  AxisOptions incremental = without_start_latency();
  incremental.homed_at_power_on = false;
  SimulatedAxis axis(incremental);
  command_move(axis, 20000, 0.0);
  axis.raise_alarm(0x01, 1.0);
  axis.power_cycle(2.0);
  EXPECT_EQ(read32(axis, 0x1014, 2.0), 0);
  EXPECT_NEAR(axis.motor_position_pulses(2.0), 20000.0, 1e-6);
  const std::uint16_t status = *axis.read_register(0x1003, 2.0);
  EXPECT_FALSE(status & kAxisStatusHomed);
  EXPECT_FALSE(status & kAxisStatusFault);
  EXPECT_TRUE(status & kAxisStatusDone);
  SimulatedAxis absolute(without_start_latency());
  command_move(absolute, 20000, 0.0);
  absolute.power_cycle(2.0);
  EXPECT_EQ(read32(absolute, 0x1014, 2.0), 20000);
  EXPECT_TRUE(*absolute.read_register(0x1003, 2.0) & kAxisStatusHomed);
}

TEST(SimulatedAxis, HomingFindsTheSwitchAndSetZeroMovesTheZero) {
  AxisOptions options = without_start_latency();
  options.home_switch_pulses = 4000;
  options.homed_at_power_on = false;
  SimulatedAxis axis(options);
  EXPECT_FALSE(*axis.read_register(0x1003, 0.0) & kAxisStatusHomed);
  ASSERT_EQ(axis.write_register(0x6002, 0x20, 0.0), 0);
  EXPECT_TRUE(*axis.read_register(0x1003, 0.01) & kAxisStatusRunning);
  const std::uint16_t status = *axis.read_register(0x1003, 10.0);
  EXPECT_TRUE(status & kAxisStatusHomed);
  EXPECT_TRUE(status & kAxisStatusDone);
  EXPECT_EQ(read32(axis, 0x1014, 10.0), 0);
  EXPECT_DOUBLE_EQ(axis.motor_position_pulses(10.0), 4000.0);
  command_move(axis, 1000, 10.0);
  ASSERT_EQ(axis.write_register(0x6002, 0x21, 20.0), 0);
  EXPECT_EQ(read32(axis, 0x1014, 20.0), 0);
  EXPECT_DOUBLE_EQ(axis.motor_position_pulses(20.0), 5000.0);
}

TEST(SimulatedAxis, RelativeModeAndUnknownValues) {
  SimulatedAxis axis(AxisOptions{});
  EXPECT_EQ(axis.write_register(0x6200, 0x07, 0.0), kModbusIllegalDataValue);
  EXPECT_EQ(axis.write_register(0x6002, 0x99, 0.0), kModbusIllegalDataValue);
  command_move(axis, 3000, 0.0);
  ASSERT_EQ(axis.write_register(0x6200, 0x41, 1.0), 0);
  ASSERT_EQ(axis.write_register(0x6002, 0x10, 1.0), 0);
  EXPECT_EQ(read32(axis, 0x1014, 2.0), 6000);
}

}  // namespace
}  // namespace scancell::simulators
