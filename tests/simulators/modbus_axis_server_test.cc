#include "simulators/modbus_axis_server.h"

#include <gtest/gtest.h>
#include <modbus/modbus.h>

#include <cstdio>
#include <memory>
#include <string>
#include <thread>

namespace scancell::simulators {
namespace {

struct Drive {
  Drive() : clock(1.0), axis(AxisOptions{}), server(axis, clock, options()) {}
  static ModbusAxisServerOptions options() {
    ModbusAxisServerOptions server;
    server.port = 0;
    return server;
  }
  WorldClock clock;
  SimulatedAxis axis;
  ModbusAxisServer server;
};

struct Client {
  explicit Client(std::uint16_t port) : context(modbus_new_tcp("127.0.0.1", port)) {
    modbus_set_slave(context, 1);
    modbus_set_response_timeout(context, 0, 300000);
    connected = modbus_connect(context) == 0;
  }
  ~Client() {
    modbus_close(context);
    modbus_free(context);
  }
  modbus_t* context;
  bool connected = false;
};

std::string run(const std::string& command) {
  std::string output;
  std::unique_ptr<FILE, decltype(&pclose)> pipe(popen((command + " 2>&1").c_str(), "r"), &pclose);
  char buffer[512];
  while (pipe && fgets(buffer, sizeof buffer, pipe.get())) output += buffer;
  return output;
}

TEST(ModbusAxisServer, ReadsAndWritesTheDefaultProfileWithLibmodbus) {
  Drive drive;
  Client client(drive.server.port());
  ASSERT_TRUE(client.connected);
  std::uint16_t registers[2];
  ASSERT_EQ(modbus_read_registers(client.context, 0x0000, 2, registers), 2);
  EXPECT_EQ((registers[0] << 16) | registers[1], 10000);
  // One FC16 for the 32-bit target, high word first, then velocity, ramps and the trigger.
  const std::uint16_t target[2] = {0x0000, 0x4E20};  // 20000
  ASSERT_EQ(modbus_write_register(client.context, 0x6200, 0x01), 1);
  ASSERT_EQ(modbus_write_registers(client.context, 0x6201, 2, target), 2);
  const std::uint16_t motion[3] = {600, 100, 100};
  ASSERT_EQ(modbus_write_registers(client.context, 0x6203, 3, motion), 3);
  ASSERT_EQ(modbus_write_register(client.context, 0x6002, 0x10), 1);
  // Running once the drive's start latency (20 ms by default) has passed.
  std::this_thread::sleep_for(std::chrono::milliseconds(40));
  std::uint16_t status = 0;
  ASSERT_EQ(modbus_read_registers(client.context, 0x1003, 1, &status), 1);
  EXPECT_TRUE(status & kAxisStatusRunning);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  ASSERT_EQ(modbus_read_registers(client.context, 0x1014, 2, registers), 2);
  EXPECT_EQ((registers[0] << 16) | registers[1], 20000);
  ASSERT_EQ(modbus_read_registers(client.context, 0x1003, 1, &status), 1);
  EXPECT_TRUE(status & kAxisStatusDone);
  // An address the drive does not have: exception 0x02.
  EXPECT_EQ(modbus_read_registers(client.context, 0x4000, 1, registers), -1);
  EXPECT_EQ(errno, EMBXILADD);
  // Feedback is read-only.
  EXPECT_EQ(modbus_write_register(client.context, 0x1014, 0), -1);
  EXPECT_EQ(errno, EMBXILADD);
}

TEST(ModbusAxisServer, InjectedExceptionsDelaysMissingRepliesAndDrops) {
  Drive drive;
  Client client(drive.server.port());
  ASSERT_TRUE(client.connected);
  std::uint16_t value = 0;
  drive.server.fail_next_requests(0x06, 2);
  EXPECT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), -1);
  EXPECT_EQ(errno, EMBXSBUSY);
  EXPECT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), -1);
  EXPECT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), 1);
  drive.server.drop_next_replies(1);
  EXPECT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), -1);
  EXPECT_EQ(errno, ETIMEDOUT);
  drive.server.set_reply_delay_ms(500);
  EXPECT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), -1);
  EXPECT_EQ(errno, ETIMEDOUT);
  drive.server.set_reply_delay_ms(0);
  modbus_flush(client.context);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  modbus_flush(client.context);
  EXPECT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), 1);
  drive.server.drop_links();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), -1);
  Client again(drive.server.port());
  ASSERT_TRUE(again.connected);
  EXPECT_EQ(modbus_read_registers(again.context, 0x1003, 1, &value), 1);
}

TEST(ModbusAxisServer, AlarmIsSeenInStatusAndAlarmRegisters) {
  Drive drive;
  Client client(drive.server.port());
  ASSERT_TRUE(client.connected);
  drive.axis.raise_alarm(0x02, drive.clock.now_s());
  std::uint16_t value = 0;
  ASSERT_EQ(modbus_read_registers(client.context, 0x2203, 1, &value), 1);
  EXPECT_EQ(value, 0x02);
  ASSERT_EQ(modbus_read_registers(client.context, 0x1003, 1, &value), 1);
  EXPECT_TRUE(value & kAxisStatusFault);
  ASSERT_EQ(modbus_write_register(client.context, 0x1801, 0x1111), 1);
  ASSERT_EQ(modbus_read_registers(client.context, 0x2203, 1, &value), 1);
  EXPECT_EQ(value, 0);
}

TEST(ModbusAxisServer, MbpollReadsAndWritesTheTurntableRegisters) {
  if (run("command -v mbpoll").empty()) GTEST_SKIP() << "mbpoll (Debian package mbpoll) is not installed";
  Drive drive;
  const std::string base = "mbpoll -m tcp -p " + std::to_string(drive.server.port()) + " -a 1 -0 -B -1 -q ";
  // 32-bit pulses per revolution, high word first.
  const std::string ppr = run(base + "-t 4:int -r 0 -c 1 127.0.0.1");
  EXPECT_NE(ppr.find("[0]: \t10000"), std::string::npos) << ppr;
  // Write the target (32-bit) and a mode, then read them back.
  EXPECT_NE(run(base + "-t 4:int -r 0x6201 127.0.0.1 -- -1234").find("Written"), std::string::npos);
  EXPECT_NE(run(base + "-t 4 -r 0x6200 127.0.0.1 1").find("Written"), std::string::npos);
  const std::string target = run(base + "-t 4:int -r 0x6201 -c 1 127.0.0.1");
  EXPECT_NE(target.find("-1234"), std::string::npos) << target;
  const std::string status = run(base + "-t 4 -r 0x1003 -c 1 127.0.0.1");
  EXPECT_NE(status.find("[4099]:"), std::string::npos) << status;
}

}  // namespace
}  // namespace scancell::simulators
