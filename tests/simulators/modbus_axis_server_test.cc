#include "simulators/modbus_axis_server.h"

#include <gtest/gtest.h>
#include <modbus/modbus.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <functional>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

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

// One request of a raw libmodbus client against a malformed reply: what it returns, its errno, how long it took.
struct Outcome {
  int rc = 0;
  int error = 0;
  double elapsed_ms = 0.0;
};

template <typename Call>
Outcome timed(Call&& call) {
  const auto start = std::chrono::steady_clock::now();
  Outcome outcome;
  errno = 0;
  outcome.rc = call();
  outcome.error = errno;
  outcome.elapsed_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return outcome;
}

TEST(ModbusAxisServer, MalformedRepliesAreErrorsToLibmodbusNotHangs) {
  Drive drive;
  Client client(drive.server.port());
  ASSERT_TRUE(client.connected);
  // The whole reply within the 300-ms response timeout: no 500-ms byte timeout on top for a cut reply.
  modbus_set_byte_timeout(client.context, 0, 0);
  constexpr double kResponseTimeoutMs = 300.0;
  std::uint16_t words[2] = {0, 0};
  const std::uint16_t target[2] = {0x0001, 0x2345};
  auto read = [&] { return modbus_read_registers(client.context, 0x0000, 2, words); };
  auto write_one = [&] { return modbus_write_register(client.context, 0x6203, 321); };
  auto write_two = [&] { return modbus_write_registers(client.context, 0x6201, 2, target); };
  struct Case {
    CorruptReply kind;
    const char* request;
    std::function<int()> call;
    int expected_errno;
  };
  const std::vector<Case> cases = {
      {CorruptReply::transaction_id, "FC03", read, EMBBADDATA},
      {CorruptReply::transaction_id, "FC06", write_one, EMBBADDATA},
      {CorruptReply::transaction_id, "FC16", write_two, EMBBADDATA},
      {CorruptReply::function_code, "FC03", read, EMBBADDATA},
      {CorruptReply::function_code, "FC06", write_one, EMBBADDATA},
      {CorruptReply::function_code, "FC16", write_two, EMBBADDATA},
      {CorruptReply::byte_count, "FC03", read, EMBBADDATA},
      {CorruptReply::byte_count, "FC16", write_two, EMBBADDATA},
      // FC06 has no count: its cut echo is waited out to the response timeout.
      {CorruptReply::byte_count, "FC06", write_one, ETIMEDOUT},
  };
  for (const Case& each : cases) {
    SCOPED_TRACE(std::string(corrupt_reply_name(each.kind)) + " on " + each.request);
    drive.server.corrupt_next_replies(1, each.kind);
    const Outcome outcome = timed(each.call);
    std::cout << "malformed reply " << corrupt_reply_name(each.kind) << " to " << each.request << ": rc " << outcome.rc
              << ", " << modbus_strerror(outcome.error) << ", " << outcome.elapsed_ms << " ms\n";
    EXPECT_EQ(outcome.rc, -1);
    EXPECT_EQ(outcome.error, each.expected_errno) << modbus_strerror(outcome.error);
    if (each.expected_errno == ETIMEDOUT) {
      EXPECT_LT(outcome.elapsed_ms, kResponseTimeoutMs + 150.0);
    } else {
      EXPECT_LT(outcome.elapsed_ms, 100.0);  // seen at once, not waited out
    }
    // The reply was framed whole (nothing of it left on the connection): the next request on it is answered.
    EXPECT_EQ(read(), 2) << modbus_strerror(errno);
  }
  // The writes under the malformed replies were carried out by the drive, as a real drive does them.
  std::uint16_t velocity = 0;
  ASSERT_EQ(modbus_read_registers(client.context, 0x6203, 1, &velocity), 1);
  EXPECT_EQ(velocity, 321);
  ASSERT_EQ(modbus_read_registers(client.context, 0x6201, 2, words), 2);
  EXPECT_EQ(words[0], target[0]);
  EXPECT_EQ(words[1], target[1]);

  // A wrong MBAP length over a correct PDU: libmodbus frames by function code and byte count and takes it.
  drive.server.corrupt_next_replies(1, CorruptReply::mbap_length);
  ASSERT_EQ(read(), 2);
  EXPECT_EQ((words[0] << 16) | words[1], 10000);  // pulses per revolution, right
  EXPECT_EQ(read(), 2);

  // Half a reply, then the drive closes: the connection is reset at once.
  drive.server.corrupt_next_replies(1, CorruptReply::truncated_then_close);
  const Outcome cut = timed(read);
  std::cout << "malformed reply truncated_then_close to FC03: rc " << cut.rc << ", " << modbus_strerror(cut.error)
            << ", " << cut.elapsed_ms << " ms\n";
  EXPECT_EQ(cut.rc, -1);
  EXPECT_EQ(cut.error, ECONNRESET) << modbus_strerror(cut.error);
  EXPECT_LT(cut.elapsed_ms, 100.0);
  Client again(drive.server.port());
  ASSERT_TRUE(again.connected);
  EXPECT_EQ(modbus_read_registers(again.context, 0x0000, 2, words), 2);

  // A count of 2 covers two requests, then replies are correct again; 0 ends a fault early.
  drive.server.corrupt_next_replies(2, CorruptReply::function_code);
  EXPECT_EQ(modbus_read_registers(again.context, 0x0000, 2, words), -1);
  EXPECT_EQ(modbus_read_registers(again.context, 0x0000, 2, words), -1);
  EXPECT_EQ(modbus_read_registers(again.context, 0x0000, 2, words), 2);
  drive.server.corrupt_next_replies(5, CorruptReply::transaction_id);
  drive.server.corrupt_next_replies(0, CorruptReply::transaction_id);
  EXPECT_EQ(modbus_read_registers(again.context, 0x0000, 2, words), 2);
}

// libmodbus' default byte timeout (0.5 s) starts once part of a reply is in: a reply cut short is waited out
// that long whatever the response timeout. Why drivers/modbus' bus disables it.
TEST(ModbusAxisServer, ACutReplyIsWaitedOutForTheByteTimeoutUnlessItIsDisabled) {
  Drive drive;
  Client client(drive.server.port());
  ASSERT_TRUE(client.connected);
  modbus_set_response_timeout(client.context, 0, 100000);
  drive.server.corrupt_next_replies(1, CorruptReply::byte_count);
  const Outcome with_byte_timeout = timed([&] { return modbus_write_register(client.context, 0x6203, 300); });
  modbus_set_byte_timeout(client.context, 0, 0);
  drive.server.corrupt_next_replies(1, CorruptReply::byte_count);
  const Outcome without = timed([&] { return modbus_write_register(client.context, 0x6203, 300); });
  std::cout << "cut FC06 echo, response timeout 100 ms: " << with_byte_timeout.elapsed_ms
            << " ms with libmodbus' default byte timeout, " << without.elapsed_ms << " ms without\n";
  EXPECT_EQ(with_byte_timeout.error, ETIMEDOUT);
  EXPECT_EQ(without.error, ETIMEDOUT);
  EXPECT_GT(with_byte_timeout.elapsed_ms, 400.0);
  EXPECT_LT(without.elapsed_ms, 200.0);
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
