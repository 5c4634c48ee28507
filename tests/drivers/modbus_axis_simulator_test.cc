// The Modbus axis driver against the simulated cell's drive (simulators/modbus_axis_server.h), whose
// ground truth (the motor's real position) checks the driver's conversions, and whose fault injections
// (busy and other exceptions, missing and malformed replies, dropped and refused links, alarms) check the
// request policy.
#include <chrono>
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

double elapsed_ms(HostClock::time_point since) {
  return std::chrono::duration<double, std::milli>(HostClock::now() - since).count();
}

// Issue 15's fault matrix, "malformed reply": libmodbus reports a reply under another transaction id, with
// the wrong function code, or one register short as EMBBADDATA (BusOutcome::corrupt). The driver flushes and
// retries; past `retries` it raises DeviceErrorKind::protocol at once (nothing is waited out), and the link
// serves the next request.
TEST(ModbusAxisSimulator, MalformedRepliesAreRetriedThenAProtocolErrorInBoundedTime) {
  for (const simulators::CorruptReply kind :
       {simulators::CorruptReply::transaction_id, simulators::CorruptReply::function_code,
        simulators::CorruptReply::byte_count}) {
    SCOPED_TRACE(simulators::corrupt_reply_name(kind));
    SimulatedDrive drive;
    ModbusAxisOptions options = drive.client_options();
    options.keepalive_interval_ms = 0;  // no background poll to take a malformed reply meant for the test
    ModbusAxis table("turntable", options);
    table.connect(deadline_in(2s));
    ASSERT_TRUE(table.move_to(72.0, 180.0, deadline_in(5s)).reached);  // 10000 pulses: a value worth checking

    drive.server.corrupt_next_replies(1, kind);  // the status read's reply; its retry is answered
    const AxisStatus status = table.status(deadline_in(2s));
    EXPECT_TRUE(status.enabled);
    EXPECT_TRUE(status.done);
    EXPECT_NEAR(status.position, 72.0, 360.0 * 2 / 50000.0);
    EXPECT_NEAR(drive.axis.feedback_pulses(drive.clock.now_s()), 10000.0, 2.0);

    drive.server.corrupt_next_replies(options.retries + 1, kind);  // every attempt of the status read
    const auto start = HostClock::now();
    const DeviceError error = error_of([&] { table.status(deadline_in(5s)); });
    const double took_ms = elapsed_ms(start);
    std::cout << "malformed reply " << simulators::corrupt_reply_name(kind) << " x" << options.retries + 1 << ": "
              << error.what() << " after " << took_ms << " ms\n";
    EXPECT_EQ(error.kind(), DeviceErrorKind::protocol);
    EXPECT_NE(std::string(error.what()).find("Invalid data"), std::string::npos) << error.what();
    EXPECT_NE(std::string(error.what()).find("after 1 retries"), std::string::npos) << error.what();
    // Seen at once, not waited out: well inside one response timeout (150 ms).
    EXPECT_LT(took_ms, 150.0);
    // Not a lost link: the axis stays ready and the next request is answered on the same link.
    EXPECT_EQ(table.state(), DeviceState::ready);
    EXPECT_NEAR(table.status(deadline_in(2s)).position, 72.0, 360.0 * 2 / 50000.0);
    EXPECT_TRUE(table.move_to(36.0, 180.0, deadline_in(5s)).reached);
  }
}

// A reply cut off, the connection then closed by the drive (or a gateway): libmodbus sees ECONNRESET, the
// driver a lost link; it reopens the link for its retry, and past `retries` raises link_lost at once.
TEST(ModbusAxisSimulator, ReplyCutOffByAClosedConnectionIsRetriedOnANewLink) {
  SimulatedDrive drive;
  ModbusAxisOptions options = drive.client_options();
  options.keepalive_interval_ms = 0;
  ModbusAxis table("turntable", options);
  table.connect(deadline_in(2s));
  drive.server.corrupt_next_replies(1, simulators::CorruptReply::truncated_then_close);
  EXPECT_TRUE(table.status(deadline_in(2s)).enabled);
  EXPECT_EQ(table.state(), DeviceState::ready);
  drive.server.corrupt_next_replies(options.retries + 1, simulators::CorruptReply::truncated_then_close);
  const auto start = HostClock::now();
  const DeviceError error = error_of([&] { table.status(deadline_in(5s)); });
  const double took_ms = elapsed_ms(start);
  std::cout << "reply cut off and closed x" << options.retries + 1 << ": " << error.what() << " after " << took_ms
            << " ms\n";
  EXPECT_EQ(error.kind(), DeviceErrorKind::link_lost);
  EXPECT_LT(took_ms, 150.0);
  EXPECT_EQ(table.state(), DeviceState::fault);  // a lost link shows until a request gets through
  EXPECT_TRUE(table.status(deadline_in(2s)).enabled);
  EXPECT_EQ(table.state(), DeviceState::ready);
}

// An FC06 echo cut after its address (FC06 has no count to get wrong): libmodbus waits for the rest, so this
// one is a timeout. Bounded by the response timeout per attempt: the bus turns libmodbus' 0.5-s byte timeout
// off (before, each attempt took 500 ms whatever response_timeout_ms said).
TEST(ModbusAxisSimulator, CutReplyIsWaitedOutForTheResponseTimeoutOnly) {
  SimulatedDrive drive;
  ModbusAxisOptions options = drive.client_options();
  options.keepalive_interval_ms = 0;
  ModbusAxis table("turntable", options);
  table.connect(deadline_in(2s));
  // The quick stop is two FC06 writes; both attempts of the first are cut.
  drive.server.corrupt_next_replies(options.retries + 1, simulators::CorruptReply::byte_count);
  const auto start = HostClock::now();
  const DeviceError error = error_of([&] { table.stop(deadline_in(5s)); });
  const double took_ms = elapsed_ms(start);
  std::cout << "cut FC06 echo x" << options.retries + 1 << ": " << error.what() << " after " << took_ms << " ms\n";
  EXPECT_EQ(error.kind(), DeviceErrorKind::timeout);
  // (retries + 1) × 150 ms and the reconnects, not (retries + 1) × 500 ms.
  EXPECT_LT(took_ms, 450.0);
  EXPECT_GT(took_ms, 250.0);
  table.stop(deadline_in(2s));
}

// A malformed reply to the status poll while the drive moves: one is retried and the move completes; more
// than `retries` fail the wait with protocol, and the driver quick-stops the drive before it throws.
TEST(ModbusAxisSimulator, MalformedReplyDuringAMoveIsRetriedOrFailsTheMoveAndStopsTheDrive) {
  SimulatedDrive drive;
  ModbusAxisOptions options = drive.client_options();
  options.keepalive_interval_ms = 0;
  ModbusAxis table("turntable", options);
  table.connect(deadline_in(2s));
  MoveId move = table.start_move(144.0, 90.0, deadline_in(1s));  // 20000 pulses, ~1.7 s
  std::this_thread::sleep_for(300ms);
  ASSERT_TRUE(drive.axis.running(drive.clock.now_s()));
  drive.server.corrupt_next_replies(1, simulators::CorruptReply::function_code);
  EXPECT_TRUE(table.wait_move(move, deadline_in(10s)).reached);
  EXPECT_NEAR(drive.axis.feedback_pulses(drive.clock.now_s()), 20000.0, 2.0);

  move = table.start_move(720.0, 90.0, deadline_in(1s));  // 8 s of travel
  std::this_thread::sleep_for(300ms);
  ASSERT_TRUE(drive.axis.running(drive.clock.now_s()));
  drive.server.corrupt_next_replies(options.retries + 1, simulators::CorruptReply::transaction_id);
  const auto start = HostClock::now();
  const DeviceError error = error_of([&] { table.wait_move(move, deadline_in(10s)); });
  const double took_ms = elapsed_ms(start);
  std::cout << "malformed status poll replies during a move: " << error.what() << " after " << took_ms << " ms\n";
  EXPECT_EQ(error.kind(), DeviceErrorKind::protocol);
  EXPECT_LT(took_ms, 150.0);
  // The quick stop went out before the throw: the drive ramps down (200 ms per 1000 rpm) and stays stopped.
  std::this_thread::sleep_for(300ms);
  const double stopped_at = drive.axis.feedback_pulses(drive.clock.now_s());
  EXPECT_FALSE(drive.axis.running(drive.clock.now_s()));
  std::this_thread::sleep_for(200ms);
  EXPECT_NEAR(drive.axis.feedback_pulses(drive.clock.now_s()), stopped_at, 2.0);
  EXPECT_LT(stopped_at, 100000.0 * 0.5);  // far short of 720° (100000 pulses)
  // Ready for the next move: nothing was abandoned.
  EXPECT_EQ(table.state(), DeviceState::ready);
  EXPECT_TRUE(table.move_to(144.0, 180.0, deadline_in(10s)).reached);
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
