// scancell-sim as a process: ports from --ports-file (all 0 = free ports, so tests run in parallel), the
// ABB link and Modbus reachable, faults through the control endpoint, and — in its own network namespace —
// the default ports with third-party clients (arv-tool-0.8, mbpoll).
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <modbus/modbus.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <memory>
#include <thread>

#include <nlohmann/json.hpp>

#include "abb_link_test_client.h"
#include "support/child_process.h"
#include "support/temp_directory.h"

namespace scancell::simulators {
namespace {

using nlohmann::json;
namespace link = drivers::abb;

const std::string kSimulator = std::string(SCANCELL_BINARY_DIR) + "/simulators/scancell-sim";

std::string run(const std::string& command) {
  std::string output;
  std::unique_ptr<FILE, decltype(&pclose)> pipe(popen((command + " 2>&1").c_str(), "r"), &pclose);
  char buffer[1024];
  while (pipe && fgets(buffer, sizeof buffer, pipe.get())) output += buffer;
  return output;
}

// One request line to the control endpoint, one reply line back.
json control(std::uint16_t port, const json& request) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(port);
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    ::close(fd);
    return json{{"ok", false}, {"error", "connect"}};
  }
  const std::string line = request.dump() + "\n";
  ::send(fd, line.data(), line.size(), MSG_NOSIGNAL);
  std::string reply;
  char chunk[65536];
  while (reply.find('\n') == std::string::npos) {
    pollfd descriptor{fd, POLLIN, 0};
    if (::poll(&descriptor, 1, 3000) <= 0) break;
    const ssize_t n = ::recv(fd, chunk, sizeof chunk, 0);
    if (n <= 0) break;
    reply.append(chunk, static_cast<std::size_t>(n));
  }
  ::close(fd);
  return reply.empty() ? json{{"ok", false}, {"error", "no reply"}} : json::parse(reply.substr(0, reply.find('\n')));
}

struct Simulator {
  explicit Simulator(std::vector<std::string> extra = {}) : directory("scancell-sim-test") {
    std::vector<std::string> argv{kSimulator,           "--no-camera",
                                  "--abb-command-port", "0",
                                  "--abb-stream-port",  "0",
                                  "--turntable-port",   "0",
                                  "--stage-port",       "0",
                                  "--control-port",     "0",
                                  "--ports-file",       (directory / "ports.json").string()};
    argv.insert(argv.end(), extra.begin(), extra.end());
    process = std::make_unique<scancell::testing::ChildProcess>(argv, (directory / "log.txt").string());
    const auto line =
        scancell::testing::wait_for_file_line((directory / "ports.json").string(), std::chrono::seconds(10));
    if (line) ports = json::parse(*line);
  }
  scancell::testing::TempDirectory directory;
  std::unique_ptr<scancell::testing::ChildProcess> process;
  json ports;
};

TEST(ScancellSim, ServesTheAbbLinkAndModbusOnFreePortsAndWritesThemDown) {
  Simulator simulator;
  ASSERT_TRUE(simulator.ports.is_object());
  for (const char* key : {"abb_command", "abb_stream", "turntable_modbus", "stage_modbus", "control"}) {
    ASSERT_TRUE(simulator.ports.contains(key)) << key;
    EXPECT_GT(simulator.ports[key].get<int>(), 0) << key;
  }
  testing::AbbLinkTestClient command(simulator.ports["abb_command"].get<std::uint16_t>());
  const auto info = command.request(link::MessageType::info, 1);
  ASSERT_TRUE(info.has_value());
  EXPECT_EQ(std::string(info->payload.begin(), info->payload.end()).rfind("robot_type=IRB 4400/60", 0), 0u);
  modbus_t* context = modbus_new_tcp("127.0.0.1", simulator.ports["stage_modbus"].get<int>());
  ASSERT_EQ(modbus_connect(context), 0);
  std::uint16_t registers[2];
  EXPECT_EQ(modbus_read_registers(context, 0x0000, 2, registers), 2);
  modbus_close(context);
  modbus_free(context);
  const json time = control(simulator.ports["control"].get<std::uint16_t>(), {{"command", "time"}});
  EXPECT_TRUE(time.value("ok", false));
  EXPECT_GE(time.value("world_time_s", -1.0), 0.0);
}

TEST(ScancellSim, FaultsThroughTheControlEndpointAreSeenByClients) {
  Simulator simulator;
  ASSERT_TRUE(simulator.ports.is_object());
  const auto control_port = simulator.ports["control"].get<std::uint16_t>();
  // Modbus exception 0x04 on the turntable.
  EXPECT_TRUE(control(control_port, {{"device", "turntable"}, {"kind", "exception"}, {"code", 4}, {"count", 1}})
                  .value("ok", false));
  modbus_t* context = modbus_new_tcp("127.0.0.1", simulator.ports["turntable_modbus"].get<int>());
  ASSERT_EQ(modbus_connect(context), 0);
  std::uint16_t value = 0;
  EXPECT_EQ(modbus_read_registers(context, 0x1003, 1, &value), -1);
  EXPECT_EQ(errno, EMBXSFAIL);
  // A turntable alarm.
  EXPECT_TRUE(control(control_port, {{"device", "turntable"}, {"kind", "alarm"}, {"code", 2}}).value("ok", false));
  ASSERT_EQ(modbus_read_registers(context, 0x2203, 1, &value), 1);
  EXPECT_EQ(value, 2);
  modbus_close(context);
  modbus_free(context);
  // An unreachable robot target and a dropped link.
  testing::AbbLinkTestClient command(simulator.ports["abb_command"].get<std::uint16_t>());
  EXPECT_TRUE(control(control_port, {{"device", "robot"}, {"kind", "unreachable_target"}}).value("ok", false));
  const auto pose_reply = command.request(link::MessageType::get_pose, 1);
  ASSERT_TRUE(pose_reply.has_value());
  link::PayloadReader reader(pose_reply->payload.data(), pose_reply->payload.size());
  reader.time();
  link::PayloadWriter move;
  move.pose(reader.pose());
  move.f32(100.0);
  EXPECT_EQ(command.request(link::MessageType::move_l, 2, move.bytes())->header.status, -4);
  EXPECT_TRUE(control(control_port, {{"device", "robot"}, {"kind", "drop_link"}}).value("ok", false));
  EXPECT_TRUE(command.closed_by_peer(std::chrono::seconds(2)));
  // Unknown faults are refused with a reason.
  const json bad = control(control_port, {{"device", "robot"}, {"kind", "explode"}});
  EXPECT_FALSE(bad.value("ok", true));
  EXPECT_NE(bad.value("error", "").find("unknown"), std::string::npos);
}

TEST(ScancellSim, ScheduledFaultFromTheCommandLine) {
  // Down from world time 1.5 s for 1 s (generous, so a loaded machine's slow start-up still sees it whole).
  Simulator simulator({"--fault", "1.5:robot:link_down:duration_s=1.0"});
  ASSERT_TRUE(simulator.ports.is_object());
  const auto port = simulator.ports["abb_command"].get<std::uint16_t>();
  const auto control_port = simulator.ports["control"].get<std::uint16_t>();
  {
    testing::AbbLinkTestClient before(port);
    EXPECT_TRUE(before.request(link::MessageType::ping, 1).has_value());
    EXPECT_LT(control(control_port, {{"command", "time"}}).value("world_time_s", 99.0), 1.5) << "connected in time";
    EXPECT_TRUE(before.closed_by_peer(std::chrono::seconds(5))) << "the link goes down at 1.5 s";
  }
  // It comes back after 1 s: a reconnecting client gets through within a few seconds.
  bool back = false;
  for (int attempt = 0; attempt < 50 && !back; ++attempt) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    testing::AbbLinkTestClient after(port);
    back = after.request(link::MessageType::ping, 2, {}, std::chrono::milliseconds(300)).has_value();
  }
  EXPECT_TRUE(back);
  EXPECT_GE(control(control_port, {{"command", "time"}}).value("world_time_s", 0.0), 2.5);
}

TEST(ScancellSim, RefusesABadSceneWithAClearMessage) {
  scancell::testing::TempDirectory directory("scancell-sim-bad");
  std::ofstream(directory / "scene.json") << R"({"turntable": {"gear_ratio": -3}})";
  const std::string output = run(kSimulator + " --no-camera --scene " + (directory / "scene.json").string());
  EXPECT_NE(output.find("turntable.gear_ratio"), std::string::npos) << output;
}

TEST(ScancellSim, DefaultPortsWithArvToolAndMbpollInItsOwnNetworkNamespace) {
  if (run("command -v unshare && command -v arv-tool-0.8 && command -v mbpoll").find("mbpoll") == std::string::npos) {
    GTEST_SKIP() << "needs unshare, arv-tool-0.8 (aravis-tools-cli) and mbpoll";
  }
  scancell::testing::TempDirectory directory("scancell-sim-netns");
  const std::string script = directory.path().string() + "/run.sh";
  std::ofstream(script)
      << "set -e\nip link set lo up\n"
      << kSimulator << " > " << directory.path().string() << "/out.txt 2>&1 &\n"
      << "pid=$!\n"
      << "for i in $(seq 50); do grep -q abb_command " << directory.path().string()
      << "/out.txt 2>/dev/null && break; sleep 0.1; done\n"
      << "cat " << directory.path().string() << "/out.txt\n"
      << "arv-tool-0.8\n"
      << "arv-tool-0.8 -a 127.0.0.1 control Width Height PixelFormat UserOutputSelector UserOutputValue\n"
      << "mbpoll -m tcp -p 1502 -a 1 -0 -B -1 -q -t 4:int -r 0 -c 1 127.0.0.1\n"
      << "mbpoll -m tcp -p 1502 -a 1 -0 -B -1 -q -t 4 -r 0x6203 127.0.0.1 300\n"
      << "mbpoll -m tcp -p 1502 -a 1 -0 -B -1 -q -t 4 -r 0x6203 -c 1 127.0.0.1\n"
      << "kill $pid; wait $pid || true\n";
  const std::string output = run("unshare -n bash " + script);
  if (output.find("unshare failed") != std::string::npos ||
      output.find("Operation not permitted") != std::string::npos) {
    GTEST_SKIP() << "unshare -n needs root: " << output;
  }
  EXPECT_NE(output.find("\"abb_command\":5000"), std::string::npos) << output;
  EXPECT_NE(output.find("\"abb_stream\":5001"), std::string::npos) << output;
  EXPECT_NE(output.find("\"turntable_modbus\":1502"), std::string::npos) << output;
  EXPECT_NE(output.find("Aravis-Fake-SIM01 (127.0.0.1)"), std::string::npos) << output;
  EXPECT_NE(output.find("Width = 1280"), std::string::npos) << output;
  EXPECT_NE(output.find("UserOutputSelector = UserOutput0"), std::string::npos) << output;
  EXPECT_NE(output.find("[0]: \t10000"), std::string::npos) << output;
  EXPECT_NE(output.find("[25091]: \t300"), std::string::npos) << output;  // 0x6203 written and read back
}

}  // namespace
}  // namespace scancell::simulators
