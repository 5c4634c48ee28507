// The GVCP monitor probe (drivers/aravis/gvcp_monitor_probe.h): the command's bytes, the acknowledgement's
// check, and the probe against a simulated GigE camera that is there, then gone, in a network namespace of
// this test's own (port 3956).
#include "drivers/aravis/gvcp_monitor_probe.h"

#include <sched.h>

#include <array>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include <gtest/gtest.h>

#include "simulators/gige_camera.h"
#include "simulators/world.h"

namespace scancell::drivers::aravis {
namespace {

using namespace std::chrono_literals;

TEST(GvcpMonitorProbe, ReadRegisterCommandIsTheGigEVisionLayout) {
  const auto command = read_register_command(0x1234, 0x0A00);
  const std::array<std::uint8_t, 12> expected{0x42, 0x01, 0x00, 0x80, 0x00, 0x04, 0x12, 0x34, 0x00, 0x00, 0x0A, 0x00};
  EXPECT_EQ(command, expected);
}

TEST(GvcpMonitorProbe, AcknowledgementMustAnswerOurRequest) {
  // status 0, READREG_ACK, 4 bytes, ack id 0x1234, value.
  const std::array<std::uint8_t, 12> ack{0x00, 0x00, 0x00, 0x81, 0x00, 0x04, 0x12, 0x34, 0, 0, 0, 2};
  EXPECT_TRUE(is_read_register_ack(ack, 0x1234));
  EXPECT_FALSE(is_read_register_ack(ack, 0x1235));  // another request's
  // An error status (e.g. 0x8006 access denied) is still an answer: the device is there.
  auto denied = ack;
  denied[0] = 0x80;
  denied[1] = 0x06;
  EXPECT_TRUE(is_read_register_ack(denied, 0x1234));
  auto write_ack = ack;
  write_ack[3] = 0x83;  // WRITEREG_ACK
  EXPECT_FALSE(is_read_register_ack(write_ack, 0x1234));
  EXPECT_FALSE(is_read_register_ack(std::span(ack.data(), 7), 0x1234));
}

TEST(GvcpMonitorProbe, AnAddressThatIsNotIpv4IsUnavailableNotSilent) {
  EXPECT_EQ(probe_camera("camera.local"), ProbeAnswer::unavailable);
}

TEST(GvcpMonitorProbe, AnswersWhileTheCameraIsThereAndIsSilentWithinItsTriesWhenGone) {
  if (::unshare(CLONE_NEWNET) != 0) GTEST_SKIP() << "needs root for its own network namespace";
  ASSERT_EQ(std::system("ip link set lo up"), 0);
  simulators::WorldClock clock{1.0};
  simulators::World world(simulators::SceneConfig{}, clock);
  simulators::SimulatedGigeCamera camera(world, simulators::GigeCameraOptions{});
  EXPECT_EQ(probe_camera("127.0.0.1"), ProbeAnswer::answered);
  camera.disappear();
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ(probe_camera("127.0.0.1", {.per_try = 150ms, .tries = 3}), ProbeAnswer::silent);
  const auto took = std::chrono::steady_clock::now() - start;
  std::printf("probe of a gone camera: silent after %.3f s\n", std::chrono::duration<double>(took).count());
  EXPECT_GE(took, 440ms);
  EXPECT_LT(took, 1s);
  camera.reappear();
  EXPECT_EQ(probe_camera("127.0.0.1"), ProbeAnswer::answered);
}

}  // namespace
}  // namespace scancell::drivers::aravis
