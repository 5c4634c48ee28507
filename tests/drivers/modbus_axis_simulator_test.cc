// The Modbus axis driver against the simulated cell's drive (simulators/modbus_axis_server.h), whose
// ground truth (the motor's real position) checks the driver's conversions, and whose fault injections
// (busy and other exceptions, missing replies, dropped and refused links, alarms) check the request policy.
#include <thread>

#include <gtest/gtest.h>

#include "drivers/device_error.h"
#include "drivers/modbus/modbus_axis.h"
#include "simulators/modbus_axis_server.h"

namespace scancell::drivers::modbus {
namespace {

using namespace std::chrono_literals;

struct SimulatedDrive {
  SimulatedDrive() : axis(simulators::AxisOptions{}), server(axis, clock, server_options()) {}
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

}  // namespace
}  // namespace scancell::drivers::modbus
