// The Modbus axis driver against a peer nobody here wrote: Debian's pymodbus serving the default
// profile's registers with a small motion model (pymodbus_axis_server.py), over TCP and over RTU on a
// pair of pseudo-terminals. Fault tests: an alarm during a move, a Modbus exception, a reply that never
// comes (the server stopped with SIGSTOP), the drive gone in the middle of a move and back.
#include "drivers/modbus/modbus_axis.h"

#include <fcntl.h>
#include <modbus.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <termios.h>
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <memory>
#include <thread>

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include "drivers/device_error.h"
#include "support/child_process.h"
#include "support/temp_directory.h"

namespace scancell::drivers::modbus {
namespace {

using namespace std::chrono_literals;
using testing::ChildProcess;
using testing::TempDirectory;

const std::string kServerScript = std::string(SCANCELL_SOURCE_DIR) + "/tests/drivers/pymodbus_axis_server.py";

// The pymodbus drive on a TCP port of its own (0 = a free one).
class PymodbusDrive {
 public:
  explicit PymodbusDrive(const TempDirectory& directory, int port = 0, int ppr = 10000) {
    const std::string port_file = (directory / ("port-" + std::to_string(++starts_))).string();
    process_ = std::make_unique<ChildProcess>(
        std::vector<std::string>{"/usr/bin/python3", kServerScript, "--tcp-port-file", port_file, "--tcp-port",
                                 std::to_string(port), "--ppr", std::to_string(ppr)},
        (directory / "pymodbus.log").string());
    const auto line = testing::wait_for_file_line(port_file, 10s);
    if (!line) throw std::runtime_error("pymodbus server did not start");
    port_ = std::stoi(*line);
  }
  int port() const { return port_; }
  ChildProcess& process() { return *process_; }
  // Writes the fault back door (0x7000 alarm code, 0x7001 exception count) with a client of its own.
  void inject(int address, int value) {
    modbus_t* context = modbus_new_tcp("127.0.0.1", port_);
    modbus_set_slave(context, 1);
    ASSERT_EQ(modbus_connect(context), 0);
    ASSERT_EQ(modbus_write_register(context, address, static_cast<std::uint16_t>(value)), 1);
    modbus_close(context);
    modbus_free(context);
  }

 private:
  static inline int starts_ = 0;
  std::unique_ptr<ChildProcess> process_;
  int port_ = 0;
};

ModbusAxisOptions tcp_options(int port) {
  ModbusAxisOptions options;
  options.host = "127.0.0.1";
  options.port = static_cast<std::uint16_t>(port);
  options.gear_ratio = 3.0;  // 3 motor turns per table turn: 90° = 7500 pulses
  options.max_speed = 360.0;
  options.response_timeout_ms = 200;
  options.retries = 1;
  return options;
}

DeviceError device_error_of(const std::function<void()>& call) {
  try {
    call();
  } catch (const DeviceError& error) {
    return error;
  }
  ADD_FAILURE() << "no DeviceError";
  return DeviceError("none", DeviceErrorKind::protocol, "none");
}

TEST(ModbusAxisPymodbusTcp, MovesWaitForRealCompletion) {
  TempDirectory directory;
  PymodbusDrive drive(directory);
  ModbusAxis axis("turntable", tcp_options(drive.port()));
  axis.connect(deadline_in(2s));
  EXPECT_EQ(axis.state(), DeviceState::ready);
  // 90° at 180 °/s: 0.75 motor turns at 90 rpm, about 0.5 s plus the ramps.
  const auto start = HostClock::now();
  const AxisMoveResult result = axis.move_to(90.0, 180.0, deadline_in(5s));
  EXPECT_TRUE(result.reached);
  EXPECT_NEAR(result.position, 90.0, 360.0 * 2 / 30000.0);
  // The old "done" bit was set at the trigger: a driver that trusted it would return at once.
  EXPECT_GT(std::chrono::duration<double>(HostClock::now() - start).count(), 0.9 * axis.trapezoid_time_s(7500, 90.0));
  AxisStatus status = axis.status(deadline_in(1s));
  EXPECT_TRUE(status.done);
  EXPECT_FALSE(status.running);
  EXPECT_NEAR(status.position, 90.0, 0.03);
  EXPECT_NEAR(axis.move_to(-45.0, 360.0, deadline_in(5s)).position, -45.0, 0.03);
  // A move to where the axis is already is not triggered and is done at once.
  const auto again = HostClock::now();
  EXPECT_TRUE(axis.move_to(-45.0, 360.0, deadline_in(5s)).reached);
  EXPECT_LT(HostClock::now() - again, 200ms);
}

TEST(ModbusAxisPymodbusTcp, SetZeroAndHome) {
  TempDirectory directory;
  PymodbusDrive drive(directory);
  ModbusAxis axis("stage", [&] {
    auto options = tcp_options(drive.port());
    options.kind = AxisKind::linear;
    options.lead_mm = 5.0;
    options.max_speed = 50.0;
    return options;
  }());
  axis.connect(deadline_in(2s));
  EXPECT_NEAR(axis.move_to(10.0, 50.0, deadline_in(5s)).position, 10.0, 0.002);
  axis.set_zero(deadline_in(1s));
  EXPECT_NEAR(axis.status(deadline_in(1s)).position, 0.0, 0.002);
  EXPECT_NEAR(axis.move_to(-2.5, 50.0, deadline_in(5s)).position, -2.5, 0.002);
  axis.home(deadline_in(5s));
  const AxisStatus status = axis.status(deadline_in(1s));
  EXPECT_TRUE(status.homed);
  EXPECT_NEAR(status.position, 0.0, 0.002);
}

TEST(ModbusAxisPymodbusTcp, PulsesPerRevolutionMismatchRefusesEveryMove) {
  TempDirectory directory;
  PymodbusDrive drive(directory, 0, 20000);
  ModbusAxis axis("turntable", tcp_options(drive.port()));
  axis.connect(deadline_in(2s));
  EXPECT_EQ(axis.state(), DeviceState::fault);
  EXPECT_NE(axis.state_detail().find("20000 pulses per revolution"), std::string::npos) << axis.state_detail();
  EXPECT_EQ(device_error_of([&] { axis.start_move(10.0, 90.0, deadline_in(1s)); }).kind(),
            DeviceErrorKind::configuration);
}

TEST(ModbusAxisPymodbusTcp, AlarmDuringMoveStopsWithItsMeaningAndNeedsHomingAfterClear) {
  TempDirectory directory;
  PymodbusDrive drive(directory);
  ModbusAxis axis("turntable", tcp_options(drive.port()));
  axis.connect(deadline_in(2s));
  const MoveId move = axis.start_move(720.0, 90.0, deadline_in(1s));
  std::this_thread::sleep_for(300ms);
  drive.inject(0x7000, 0x01);
  const auto start = HostClock::now();
  const DeviceError error = device_error_of([&] { axis.wait_move(move, deadline_in(10s)); });
  EXPECT_LT(HostClock::now() - start, 500ms);
  EXPECT_EQ(error.kind(), DeviceErrorKind::alarm);
  EXPECT_EQ(error.code(), 0x01);
  EXPECT_NE(std::string(error.what()).find("over-current"), std::string::npos) << error.what();
  AxisStatus status = axis.status(deadline_in(1s));
  EXPECT_TRUE(status.fault);
  EXPECT_FALSE(status.running);
  EXPECT_EQ(status.alarm_text, "over-current");
  EXPECT_EQ(axis.state(), DeviceState::fault);
  EXPECT_EQ(device_error_of([&] { axis.start_move(0.0, 90.0, deadline_in(1s)); }).kind(), DeviceErrorKind::alarm);
  // Clearing loses the home on this drive: moves are refused until homed again.
  axis.clear_alarm(deadline_in(1s));
  EXPECT_EQ(device_error_of([&] { axis.start_move(0.0, 90.0, deadline_in(1s)); }).kind(), DeviceErrorKind::refused);
  EXPECT_EQ(axis.state(), DeviceState::ready);
  axis.home(deadline_in(10s));
  EXPECT_TRUE(axis.move_to(30.0, 180.0, deadline_in(5s)).reached);
}

TEST(ModbusAxisPymodbusTcp, ModbusExceptionIsReportedWithItsCode) {
  TempDirectory directory;
  PymodbusDrive drive(directory);
  ModbusAxis axis("turntable", tcp_options(drive.port()));
  axis.connect(deadline_in(2s));
  drive.inject(0x7001, 1);  // the next request gets exception 0x02
  const DeviceError error = device_error_of([&] { axis.status(deadline_in(1s)); });
  EXPECT_EQ(error.kind(), DeviceErrorKind::refused);
  EXPECT_EQ(error.code(), 2);
  EXPECT_NE(std::string(error.what()).find("illegal data address"), std::string::npos) << error.what();
  EXPECT_TRUE(axis.status(deadline_in(1s)).enabled);  // the link is fine afterwards
}

TEST(ModbusAxisPymodbusTcp, ReplyThatNeverComesTimesOutThenRecovers) {
  TempDirectory directory;
  PymodbusDrive drive(directory);
  ModbusAxis axis("turntable", tcp_options(drive.port()));
  axis.connect(deadline_in(2s));
  ::kill(drive.process().pid(), SIGSTOP);
  const auto start = HostClock::now();
  EXPECT_EQ(device_error_of([&] { axis.status(deadline_in(5s)); }).kind(), DeviceErrorKind::timeout);
  // response_timeout 200 ms × (1 + 1 retry) for the first read, no doubling by libmodbus' recovery.
  EXPECT_LT(HostClock::now() - start, 1s);
  ::kill(drive.process().pid(), SIGCONT);
  std::this_thread::sleep_for(100ms);
  EXPECT_TRUE(axis.status(deadline_in(2s)).enabled);
}

TEST(ModbusAxisPymodbusTcp, DriveGoneMidMoveGivesLinkLostAndWorksWhenBack) {
  TempDirectory directory;
  auto drive = std::make_unique<PymodbusDrive>(directory);
  const int port = drive->port();
  ModbusAxis axis("turntable", tcp_options(port));
  axis.connect(deadline_in(2s));
  const MoveId move = axis.start_move(720.0, 90.0, deadline_in(1s));
  std::this_thread::sleep_for(200ms);
  drive->process().signal_and_wait(SIGKILL, 2s);
  const auto start = HostClock::now();
  const DeviceError error = device_error_of([&] { axis.wait_move(move, deadline_in(10s)); });
  EXPECT_LT(HostClock::now() - start, 2s);
  EXPECT_EQ(error.kind(), DeviceErrorKind::link_lost) << error.what();
  // The drive comes back (power-cycled: position 0, still); the driver reopens the link by itself.
  drive.reset();
  drive = std::make_unique<PymodbusDrive>(directory, port);
  const AxisStatus status = axis.status(deadline_in(2s));
  EXPECT_FALSE(status.running);
  EXPECT_TRUE(axis.move_to(45.0, 180.0, deadline_in(5s)).reached);
}

// Two pseudo-terminals joined back to back (what `socat pty,raw pty,raw` does): each side opens a slave.
class PtyPair {
 public:
  PtyPair() {
    for (int i = 0; i < 2; ++i) {
      char name[128];
      int slave = -1;
      if (::openpty(&master_[i], &slave, name, nullptr, nullptr) != 0) throw std::runtime_error("openpty failed");
      termios raw{};
      ::tcgetattr(slave, &raw);
      ::cfmakeraw(&raw);
      ::tcsetattr(slave, TCSANOW, &raw);
      keep_open_[i] = slave;  // held so the master does not see a hang-up between opens
      path_[i] = name;
    }
    relay_ = std::thread([this] { run(); });
  }
  ~PtyPair() {
    stop_ = true;
    relay_.join();
    for (int i = 0; i < 2; ++i) {
      ::close(master_[i]);
      ::close(keep_open_[i]);
    }
  }
  const std::string& path(int side) const { return path_[side]; }

 private:
  void run() {
    pollfd fds[2] = {{master_[0], POLLIN, 0}, {master_[1], POLLIN, 0}};
    char buffer[512];
    while (!stop_) {
      if (::poll(fds, 2, 20) <= 0) continue;
      for (int i = 0; i < 2; ++i) {
        if (fds[i].revents & POLLIN) {
          const ssize_t n = ::read(master_[i], buffer, sizeof buffer);
          if (n > 0 && ::write(master_[1 - i], buffer, static_cast<std::size_t>(n)) != n) {
            // A short write to a pty master only happens when the far side stopped reading.
          }
        }
      }
    }
  }
  int master_[2] = {-1, -1};
  int keep_open_[2] = {-1, -1};
  std::string path_[2];
  std::atomic<bool> stop_{false};
  std::thread relay_;
};

TEST(ModbusAxisPymodbusRtu, MovesOverAPseudoTerminal) {
  TempDirectory directory;
  PtyPair line;
  ChildProcess server({"/usr/bin/python3", kServerScript, "--rtu", line.path(0)}, (directory / "rtu.log").string());
  ModbusAxisOptions options;
  options.transport = "rtu";
  options.device = line.path(1);
  options.gear_ratio = 3.0;
  options.max_speed = 360.0;
  options.response_timeout_ms = 300;
  options.retries = 2;
  ModbusAxis axis("turntable", options);
  // The Python server needs a moment to open its side.
  const auto until = HostClock::now() + 10s;
  for (;;) {
    try {
      axis.connect(deadline_in(2s));
      break;
    } catch (const DeviceError&) {
      if (HostClock::now() > until) throw;
      std::this_thread::sleep_for(200ms);
    }
  }
  const AxisMoveResult result = axis.move_to(60.0, 180.0, deadline_in(5s));
  EXPECT_TRUE(result.reached);
  EXPECT_NEAR(result.position, 60.0, 0.03);
  EXPECT_NEAR(axis.status(deadline_in(1s)).position, 60.0, 0.03);
}

TEST(AxisProfile, BuiltInProfilesRoundTripThroughJson) {
  for (const AxisProfile& profile : {leadshine_profile(), oriental_az_profile()}) {
    const AxisProfile back = profile_from_json(profile_to_json(profile));
    EXPECT_EQ(profile_to_json(back), profile_to_json(profile)) << profile.name;
  }
  const AxisProfile custom =
      profile_from_json(nlohmann::json{{"name", "mine"}, {"unit_id", 3}, {"word_order", "low_first"}});
  EXPECT_EQ(custom.unit_id, 3);
  EXPECT_EQ(custom.word_order, WordOrder::low_first);
  EXPECT_EQ(custom.target.address, 0x6201);  // the rest from the default
  EXPECT_THROW(profile_from_json(nlohmann::json{{"done_bit", -1}}), std::invalid_argument);
  EXPECT_THROW(profile_from_json(nlohmann::json{{"target", {{"address", 0x6201}, {"words", 1}}}}),
               std::invalid_argument);
  EXPECT_THROW(builtin_profile("acme"), std::invalid_argument);
}

TEST(AxisProfile, ThirtyTwoBitValuesInEitherWordOrder) {
  std::uint16_t first = 0, second = 0;
  split_words(static_cast<std::uint32_t>(-2), WordOrder::high_first, first, second);
  EXPECT_EQ(first, 0xFFFF);
  EXPECT_EQ(second, 0xFFFE);
  EXPECT_EQ(to_signed(join_words(first, second, WordOrder::high_first)), -2);
  // A high word ≥ 0x8000 (where a signed shift is undefined) and the low-first order.
  EXPECT_EQ(join_words(0x8001, 0x0002, WordOrder::high_first), 0x80010002u);
  EXPECT_EQ(join_words(0x0002, 0x8001, WordOrder::low_first), 0x80010002u);
  EXPECT_EQ(to_signed(0x80000000u), std::numeric_limits<std::int32_t>::min());
}

TEST(ModbusAxisOptions, ConversionsFollowGearDirectionAndZero) {
  ModbusAxisOptions options;
  options.host = "127.0.0.1";
  options.gear_ratio = 4.0;
  options.direction = -1;
  options.zero_position_pulses = 1000;
  ModbusAxis axis("turntable", options);
  EXPECT_EQ(axis.pulses_from_position(90.0), 1000 - 10000);
  EXPECT_NEAR(axis.position_from_pulses(1000 - 10000), 90.0, 1e-12);
  EXPECT_NEAR(axis.motor_rpm_from_speed(90.0), 60.0, 1e-12);  // 1/4 table turn per s × 4 = 1 motor turn/s
  // 10000 pulses = 1 turn at 60 rpm with 200 ms per 1000 rpm: ramps of 12 ms, t = 1 s + 12 ms.
  EXPECT_NEAR(axis.trapezoid_time_s(10000, 60.0), 1.012, 1e-9);
  EXPECT_THROW(ModbusAxisOptions::from_json(nlohmann::json{{"transport", "rtu"}}), std::invalid_argument);
  EXPECT_THROW(ModbusAxisOptions::from_json(nlohmann::json{{"host", "h"}, {"gear", 3}}), std::invalid_argument);
  const auto parsed =
      ModbusAxisOptions::from_json(nlohmann::json{{"host", "h"}, {"profile", "oriental_az"}, {"kind", "linear"}});
  EXPECT_EQ(parsed.profile.name, "oriental_az");
  EXPECT_EQ(parsed.kind, AxisKind::linear);
}

}  // namespace
}  // namespace scancell::drivers::modbus
