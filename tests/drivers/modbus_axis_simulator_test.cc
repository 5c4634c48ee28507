// The Modbus axis driver against the simulated cell's drive (simulators/modbus_axis_server.h), whose
// ground truth (the motor's real position) checks the driver's conversions, and whose fault injections
// (busy and other exceptions, missing replies, dropped and refused links, alarms) check the request policy.
#include <iostream>
#include <thread>

#include <gtest/gtest.h>

#include "drivers/device_error.h"
#include "drivers/modbus/modbus_axis.h"
#include "simulators/modbus_axis_server.h"

namespace scancell::drivers::modbus {
namespace {

using namespace std::chrono_literals;

struct SimulatedDrive {
  explicit SimulatedDrive(const simulators::AxisOptions& drive = {})
      : axis(drive), server(axis, clock, server_options()) {}
  static simulators::ModbusAxisServerOptions server_options() {
    simulators::ModbusAxisServerOptions options;
    options.port = 0;
    return options;
  }
  ModbusAxisOptions client_options() const {
    ModbusAxisOptions options;
    options.host = "127.0.0.1";
    options.port = server.port();
    options.gear_ratio = 5.0;
    options.max_speed = 360.0;
    options.response_timeout_ms = 150;
    options.retries = 1;
    return options;
  }
  simulators::WorldClock clock;
  simulators::SimulatedAxis axis;
  simulators::ModbusAxisServer server;
};

DeviceError error_of(const std::function<void()>& call) {
  try {
    call();
  } catch (const DeviceError& error) {
    return error;
  }
  ADD_FAILURE() << "no DeviceError";
  return DeviceError("none", DeviceErrorKind::protocol, "none");
}

TEST(ModbusAxisSimulator, MoveLandsWhereTheTruthSays) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  const AxisMoveResult result = table.move_to(72.0, 180.0, deadline_in(5s));
  ASSERT_TRUE(result.reached);
  // 72° of table = 1 motor turn (gear 5) = 10000 pulses, in the simulator's own account.
  EXPECT_NEAR(drive.axis.feedback_pulses(drive.clock.now_s()), 10000.0, 2.0);
  EXPECT_NEAR(result.position, 72.0, 360.0 * 2 / 50000.0);
  EXPECT_FALSE(drive.axis.running(drive.clock.now_s()));
}

TEST(ModbusAxisSimulator, BusyIsRetriedOtherExceptionsAreReported) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  drive.server.fail_next_requests(0x06, 2);  // within busy_retries (3)
  EXPECT_TRUE(table.status(deadline_in(2s)).enabled);
  drive.server.fail_next_requests(0x04, 1);
  const DeviceError error = error_of([&] { table.status(deadline_in(1s)); });
  EXPECT_EQ(error.kind(), DeviceErrorKind::refused);
  EXPECT_EQ(error.code(), 0x04);
  EXPECT_NE(std::string(error.what()).find("slave device failure"), std::string::npos) << error.what();
}

TEST(ModbusAxisSimulator, MissingRepliesAreRetriedThenTimeOutInBoundedTime) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  drive.server.drop_next_replies(1);
  EXPECT_TRUE(table.status(deadline_in(2s)).enabled);  // one retry covers one lost reply
  drive.server.drop_next_replies(10);
  const auto start = HostClock::now();
  EXPECT_EQ(error_of([&] { table.status(deadline_in(5s)); }).kind(), DeviceErrorKind::timeout);
  // 150 ms × 2 attempts, and no doubling by libmodbus' error recovery.
  EXPECT_LT(HostClock::now() - start, 700ms);
}

TEST(ModbusAxisSimulator, LinkDroppedMidMoveIsReopenedAndTheMoveCompletes) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  const MoveId move = table.start_move(144.0, 90.0, deadline_in(1s));
  std::this_thread::sleep_for(300ms);
  drive.server.drop_links();
  EXPECT_TRUE(table.wait_move(move, deadline_in(10s)).reached);
  EXPECT_NEAR(drive.axis.feedback_pulses(drive.clock.now_s()), 20000.0, 2.0);
}

TEST(ModbusAxisSimulator, LinkDownMidMoveFailsBoundedThenStopsTheDriveWhenBack) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  const MoveId move = table.start_move(720.0, 90.0, deadline_in(1s));  // 8 s of travel
  std::this_thread::sleep_for(300ms);
  drive.server.set_link_down(true);
  drive.server.drop_links();
  const auto start = HostClock::now();
  EXPECT_EQ(error_of([&] { table.wait_move(move, deadline_in(10s)); }).kind(), DeviceErrorKind::link_lost);
  EXPECT_LT(HostClock::now() - start, 2s);
  drive.server.set_link_down(false);
  // The first request after the link is back stops the abandoned move before anything else.
  const AxisStatus status = table.status(deadline_in(2s));
  std::this_thread::sleep_for(200ms);
  EXPECT_FALSE(drive.axis.running(drive.clock.now_s()));
  EXPECT_LT(status.position, 700.0);
  EXPECT_TRUE(table.move_to(36.0, 180.0, deadline_in(10s)).reached);
}

TEST(ModbusAxisSimulator, DisconnectStopsARunningMove) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  table.start_move(720.0, 90.0, deadline_in(1s));
  std::this_thread::sleep_for(200ms);
  ASSERT_TRUE(drive.axis.running(drive.clock.now_s()));
  table.disconnect();
  std::this_thread::sleep_for(200ms);  // the quick-stop ramp
  EXPECT_FALSE(drive.axis.running(drive.clock.now_s()));
}

TEST(ModbusAxisSimulator, AlarmStopsTheMoveWithItsMeaning) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  const MoveId move = table.start_move(360.0, 90.0, deadline_in(1s));
  std::this_thread::sleep_for(200ms);
  drive.axis.raise_alarm(0x02, drive.clock.now_s());
  const DeviceError error = error_of([&] { table.wait_move(move, deadline_in(10s)); });
  EXPECT_EQ(error.kind(), DeviceErrorKind::alarm);
  EXPECT_NE(std::string(error.what()).find("over-voltage"), std::string::npos) << error.what();
  EXPECT_FALSE(drive.axis.running(drive.clock.now_s()));
}

DeviceState wait_for_state_change(const Axis& axis, DeviceState from, std::chrono::milliseconds within,
                                  double& after_s) {
  const auto start = HostClock::now();
  while (axis.state() == from && HostClock::now() - start < within) std::this_thread::sleep_for(5ms);
  after_s = std::chrono::duration<double>(HostClock::now() - start).count();
  return axis.state();
}

// Issue 15: a killed drive showed `ready` (the state ignored the link and nothing polled it). The idle
// axis' keep-alive poll shows it as `fault` within interval (0.5 s) + the request policy (2 × 150 ms).
TEST(ModbusAxisSimulator, DeadDriveShowsFaultWithinBoundedTime) {
  SimulatedDrive drive;
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  ASSERT_EQ(table.state(), DeviceState::ready);
  drive.server.set_link_down(true);
  double seen_s = 0.0;
  EXPECT_EQ(wait_for_state_change(table, DeviceState::ready, 3000ms, seen_s), DeviceState::fault);
  EXPECT_LT(seen_s, 1.2);
  std::cout << "dead drive seen after " << seen_s << " s: " << table.state_detail() << "\n";
  drive.server.set_link_down(false);
  table.connect(deadline_in(2s));  // what the daemon's supervisor does for a device in fault
  EXPECT_EQ(table.state(), DeviceState::ready);
  // An alarm raised at rest is seen the same way.
  drive.axis.raise_alarm(0x01, drive.clock.now_s());
  EXPECT_EQ(wait_for_state_change(table, DeviceState::ready, 3000ms, seen_s), DeviceState::fault);
  EXPECT_LT(seen_s, 1.2);
}

// Issue 15: after a drive power cycle a move relative to the drive's new power-on zero was accepted. A
// never-homed drive, one whose power cycle lost the home, and (without a homed bit) one whose position
// changed while the link was down may not move before home(); the error says why.
TEST(ModbusAxisSimulator, NeverHomedOrPowerCycledAxisMustBeHomedBeforeItMoves) {
  simulators::AxisOptions incremental;
  incremental.homed_at_power_on = false;
  SimulatedDrive drive(incremental);
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  EXPECT_TRUE(table.status(deadline_in(1s)).homing_required);
  const DeviceError never = error_of([&] { table.start_move(10.0, 90.0, deadline_in(1s)); });
  EXPECT_EQ(never.kind(), DeviceErrorKind::refused);
  EXPECT_NE(std::string(never.what()).find("homing required"), std::string::npos) << never.what();
  table.home(deadline_in(10s));
  EXPECT_FALSE(table.status(deadline_in(1s)).homing_required);
  ASSERT_TRUE(table.move_to(36.0, 180.0, deadline_in(5s)).reached);
  drive.axis.power_cycle(drive.clock.now_s());
  drive.server.drop_links();
  std::this_thread::sleep_for(50ms);
  table.connect(deadline_in(2s));
  const DeviceError cycled = error_of([&] { table.start_move(10.0, 90.0, deadline_in(1s)); });
  EXPECT_EQ(cycled.kind(), DeviceErrorKind::refused);
  EXPECT_NE(std::string(cycled.what()).find("not homed"), std::string::npos) << cycled.what();
  table.home(deadline_in(10s));
  ASSERT_TRUE(table.move_to(36.0, 180.0, deadline_in(5s)).reached);
  // The truth: 36° of table from the home switch, not from wherever the power cycle left it.
  EXPECT_NEAR(drive.axis.motor_position_pulses(drive.clock.now_s()) - drive.axis.zero_offset_pulses(), 5000.0, 2.0);
}

TEST(ModbusAxisSimulator, WithoutAHomedBitThePositionIsConfirmedAfterAReconnect) {
  simulators::AxisOptions incremental;
  incremental.homed_at_power_on = false;
  SimulatedDrive drive(incremental);
  ModbusAxisOptions options = drive.client_options();
  options.profile.homed_bit = -1;  // a drive that does not report "homed"
  options.keepalive_interval_ms = 0;
  ModbusAxis table("turntable", options);
  table.connect(deadline_in(2s));
  ASSERT_TRUE(table.move_to(36.0, 180.0, deadline_in(5s)).reached);
  drive.server.drop_links();  // a reconnect with the position unchanged: confirmed, may move
  table.connect(deadline_in(2s));
  ASSERT_TRUE(table.move_to(72.0, 180.0, deadline_in(5s)).reached);
  drive.axis.power_cycle(drive.clock.now_s());
  drive.server.drop_links();
  table.connect(deadline_in(2s));
  const DeviceError moved = error_of([&] { table.start_move(10.0, 90.0, deadline_in(1s)); });
  EXPECT_EQ(moved.kind(), DeviceErrorKind::refused);
  EXPECT_NE(std::string(moved.what()).find("position changed"), std::string::npos) << moved.what();
  table.home(deadline_in(10s));
  EXPECT_TRUE(table.move_to(10.0, 180.0, deadline_in(5s)).reached);
  // After an alarm, with no homed bit to say the home survived: homing again.
  drive.axis.raise_alarm(0x01, drive.clock.now_s());
  table.clear_alarm(deadline_in(1s));
  EXPECT_EQ(error_of([&] { table.start_move(20.0, 90.0, deadline_in(1s)); }).kind(), DeviceErrorKind::refused);
}

// A drive power cycle under a move (incremental encoder): the link drops and is reopened on a drive that
// counts from 0 and is not homed. The wait fails at once with a clear error (not at the move's own
// deadline), and the axis must be homed before it moves again.
TEST(ModbusAxisSimulator, PowerCycleDuringAMoveFailsItAtOnceAndRequiresHoming) {
  simulators::AxisOptions incremental;
  incremental.homed_at_power_on = false;
  SimulatedDrive drive(incremental);
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  table.home(deadline_in(10s));
  const MoveId move = table.start_move(720.0, 90.0, deadline_in(1s));  // 8 s of travel
  std::this_thread::sleep_for(300ms);
  drive.axis.power_cycle(drive.clock.now_s());
  drive.server.drop_links();
  const auto cycled = HostClock::now();
  const DeviceError error = error_of([&] { table.wait_move(move, deadline_in(20s)); });
  const double seen_s = std::chrono::duration<double>(HostClock::now() - cycled).count();
  EXPECT_EQ(error.kind(), DeviceErrorKind::motion_failed);
  EXPECT_NE(std::string(error.what()).find("lost its home"), std::string::npos) << error.what();
  EXPECT_LT(seen_s, 1.0);
  std::cout << "power cycle mid-move: motion_failed after " << seen_s << " s\n";
  EXPECT_FALSE(drive.axis.running(drive.clock.now_s()));
  EXPECT_EQ(error_of([&] { table.start_move(10.0, 90.0, deadline_in(1s)); }).kind(), DeviceErrorKind::refused);
}

// Issue 15: the simulated drive reported running 0.3 ms after the trigger, so the stale-done race of
// modbus-axis.md (the old "done" still set right after the trigger) never happened. With the start latency
// it does, on every move; the driver waits for the start sign and lands on the target.
TEST(ModbusAxisSimulator, StaleDoneDuringTheStartLatencyIsNotTakenForTheEnd) {
  simulators::AxisOptions slow_start;
  slow_start.start_latency_s = 0.080;
  SimulatedDrive drive(slow_start);
  ModbusAxis table("turntable", drive.client_options());
  table.connect(deadline_in(2s));
  for (double target : {20.0, 50.0, 10.0}) {
    const MoveId move = table.start_move(target, 180.0, deadline_in(1s));
    // Right after the trigger the drive still says done, not running, at the old position.
    const std::uint16_t bits = drive.axis.status_bits(drive.clock.now_s());
    EXPECT_TRUE(bits & simulators::kAxisStatusDone);
    EXPECT_FALSE(bits & simulators::kAxisStatusRunning);
    const AxisMoveResult result = table.wait_move(move, deadline_in(5s));
    ASSERT_TRUE(result.reached);
    EXPECT_NEAR(result.position, target, 0.01);
    EXPECT_NEAR(drive.axis.feedback_pulses(drive.clock.now_s()), table.pulses_from_position(target), 2.0);
  }
}

}  // namespace
}  // namespace scancell::drivers::modbus
