#include "simulators/abb_link_server.h"

#include <gtest/gtest.h>

#include <thread>

#include "abb_link_test_client.h"
#include "drivers/abb/scanlink_protocol.h"
#include "drivers/robot.h"

namespace scancell::simulators {
namespace {

namespace link = drivers::abb;
using testing::AbbLinkTestClient;
using testing::Frame;

struct Cell {
  explicit Cell(double time_scale = 1.0)
      : clock(time_scale), robot(options()), server(robot, clock, server_options()) {}
  static RobotOptions options() {
    RobotOptions robot_options;
    robot_options.repeatability_mm = 0.0;
    robot_options.repeatability_deg = 0.0;
    return robot_options;
  }
  static AbbLinkServerOptions server_options() {
    AbbLinkServerOptions server;
    server.command_port = 0;
    server.stream_port = 0;
    return server;
  }
  WorldClock clock;
  SimulatedRobot robot;
  AbbLinkServer server;
};

std::vector<std::uint8_t> move_l_payload(const geometry::AbbPose& pose, double speed_mm_s) {
  link::PayloadWriter payload;
  payload.pose(pose);
  payload.f32(speed_mm_s);
  return payload.bytes();
}

geometry::AbbPose current_pose(AbbLinkTestClient& client) {
  const auto reply = client.request(link::MessageType::get_pose, 99);
  EXPECT_TRUE(reply.has_value());
  EXPECT_EQ(reply->payload.size(), 60u);
  link::PayloadReader reader(reply->payload.data(), reply->payload.size());
  reader.time();
  return reader.pose();
}

TEST(AbbLinkServer, AnswersPingInfoPoseStatusAndClock) {
  Cell cell;
  AbbLinkTestClient client(cell.server.command_port());
  const auto ping = client.request(link::MessageType::ping, 1);
  ASSERT_TRUE(ping.has_value());
  EXPECT_EQ(ping->header.status, 0);
  EXPECT_EQ(ping->header.length, 12u);
  const auto info = client.request(link::MessageType::info, 2);
  ASSERT_TRUE(info.has_value());
  const std::string text(info->payload.begin(), info->payload.end());
  EXPECT_EQ(text.rfind("robot_type=IRB 4400/60;serial=", 0), 0u) << text;
  const auto pose = client.request(link::MessageType::get_pose, 3);
  ASSERT_TRUE(pose.has_value());
  link::PayloadReader reader(pose->payload.data(), pose->payload.size());
  const double time = reader.time();
  EXPECT_GT(time, cell.robot.options().clock_offset_s - 1);
  const geometry::AbbPose flange = reader.pose();
  const auto expected = geometry::abb_pose_from_isometry(cell.robot.nominal_model().forward({0, 0, 0, 0, 30, 0}));
  EXPECT_NEAR(flange.x_mm, expected.x_mm, 1e-3);
  EXPECT_NEAR(flange.z_mm, expected.z_mm, 1e-3);
  const auto joints = reader.joints();
  EXPECT_NEAR(joints[4], 30.0, 1e-5);
  const auto status = client.request(link::MessageType::status, 4);
  ASSERT_TRUE(status.has_value());
  link::PayloadReader status_reader(status->payload.data(), status->payload.size());
  {
    const drivers::RobotFlags flags = drivers::RobotFlags::from_bits(status_reader.u32());
    EXPECT_TRUE(flags.motors_on && flags.automatic && flags.in_position && !flags.moving && !flags.error);
  }
  EXPECT_EQ(status_reader.i32(), 0);
  const auto clock = client.request(link::MessageType::clock, 5);
  ASSERT_TRUE(clock.has_value());
  EXPECT_EQ(clock->payload.size(), 8u);
}

TEST(AbbLinkServer, MoveWithPoseStreamAt250HzAndMonotonicControllerTime) {
  Cell cell;
  AbbLinkTestClient command(cell.server.command_port());
  AbbLinkTestClient stream(cell.server.stream_port());
  link::PayloadWriter period;
  period.u32(4);
  const auto started = stream.request(link::MessageType::stream_start, 1, period.bytes());
  ASSERT_TRUE(started.has_value());
  EXPECT_EQ(started->header.status, 0);

  geometry::AbbPose target = current_pose(command);
  target.y_mm += 60.0;
  const auto accepted = command.request(link::MessageType::move_l, 42, move_l_payload(target, 200.0));
  ASSERT_TRUE(accepted.has_value());
  EXPECT_EQ(accepted->header.status, 0);
  EXPECT_EQ(accepted->payload.size(), 0u);
  const auto busy = command.request(link::MessageType::move_l, 43, move_l_payload(target, 200.0));
  ASSERT_TRUE(busy.has_value());
  EXPECT_EQ(busy->header.status, abb_status::busy);
  const auto info_busy = command.request(link::MessageType::info, 44);
  EXPECT_EQ(info_busy->header.status, abb_status::busy);

  const auto done = command.read(std::chrono::seconds(3));
  ASSERT_TRUE(done.has_value());
  EXPECT_EQ(done->header.type, link::type_code(link::MessageType::motion_done));
  EXPECT_EQ(done->header.sequence, 42u);
  EXPECT_EQ(done->header.status, 0);
  ASSERT_EQ(done->payload.size(), 36u);
  link::PayloadReader done_reader(done->payload.data(), done->payload.size());
  const double done_time = done_reader.time();
  const geometry::AbbPose reached = done_reader.pose();
  EXPECT_NEAR(reached.y_mm, target.y_mm, 1e-3);

  // Samples: sequence from 0, controller times monotonic, every 4 ms.
  std::vector<double> times;
  std::uint32_t expected_sequence = 0;
  bool saw_moving = false;
  while (times.empty() || times.back() < done_time + 0.05) {
    const auto sample = stream.read(std::chrono::seconds(1));
    ASSERT_TRUE(sample.has_value());
    ASSERT_EQ(sample->header.type, link::type_code(link::MessageType::pose_sample));
    ASSERT_EQ(sample->payload.size(), 64u);
    EXPECT_EQ(sample->header.sequence, expected_sequence++);
    link::PayloadReader reader(sample->payload.data(), sample->payload.size());
    times.push_back(reader.time());
    reader.pose();
    reader.joints();
    saw_moving = saw_moving || drivers::RobotFlags::from_bits(reader.u32()).moving;
  }
  EXPECT_TRUE(saw_moving);
  ASSERT_GT(times.size(), 50u);
  for (std::size_t i = 1; i < times.size(); ++i) EXPECT_GT(times[i], times[i - 1]);
  const double mean_period = (times.back() - times.front()) / static_cast<double>(times.size() - 1);
  EXPECT_NEAR(mean_period, 0.004, 0.0004) << "250 Hz";
  stream.request(link::MessageType::stream_stop, 2);
}

TEST(AbbLinkServer, StopOnTheStreamPortEndsTheMoveWithMinusSeven) {
  Cell cell;
  AbbLinkTestClient command(cell.server.command_port());
  AbbLinkTestClient stream(cell.server.stream_port());
  geometry::AbbPose target = current_pose(command);
  target.y_mm += 300.0;
  ASSERT_EQ(command.request(link::MessageType::move_l, 7, move_l_payload(target, 100.0))->header.status, 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const auto stopped = stream.request(link::MessageType::stop, 8);
  ASSERT_TRUE(stopped.has_value());
  EXPECT_EQ(stopped->header.status, 0);
  const auto done = command.read(std::chrono::seconds(2));
  ASSERT_TRUE(done.has_value());
  EXPECT_EQ(done->header.type, link::type_code(link::MessageType::motion_done));
  EXPECT_EQ(done->header.sequence, 7u);
  EXPECT_EQ(done->header.status, abb_status::stopped);
}

TEST(AbbLinkServer, RefusesBadRequestsWithTheDocumentedStatus) {
  Cell cell;
  AbbLinkTestClient command(cell.server.command_port());
  // Unknown type, and a type not served on this port: −2.
  EXPECT_EQ(command.request(static_cast<link::MessageType>(77), 1)->header.status, abb_status::unknown_type);
  EXPECT_EQ(command.request(link::MessageType::stream_start, 2, std::vector<std::uint8_t>(4, 0))->header.status,
            abb_status::unknown_type);
  // Wrong payload size: −1.
  EXPECT_EQ(command.request(link::MessageType::move_l, 3, std::vector<std::uint8_t>(8, 0))->header.status,
            abb_status::bad_message);
  // A non-normalised quaternion, and a zero speed: −1.
  geometry::AbbPose pose = current_pose(command);
  geometry::AbbPose bad = pose;
  bad.q1 *= 1.1;
  EXPECT_EQ(command.request(link::MessageType::move_l, 4, move_l_payload(bad, 100.0))->header.status,
            abb_status::bad_message);
  EXPECT_EQ(command.request(link::MessageType::move_l, 5, move_l_payload(pose, 0.0))->header.status,
            abb_status::bad_message);
  // Unreachable: −4; above the maximum speed: −5.
  geometry::AbbPose far = pose;
  far.x_mm = 4000.0;
  EXPECT_EQ(command.request(link::MessageType::move_l, 6, move_l_payload(far, 100.0))->header.status,
            abb_status::unreachable);
  EXPECT_EQ(command.request(link::MessageType::move_l, 7, move_l_payload(pose, 1e6))->header.status,
            abb_status::outside_limits);
  // MOVE_J outside limits: −5; speed percent over 100: −1.
  link::PayloadWriter joints;
  joints.joints({0, 0, 80, 0, 0, 0});
  joints.f32(50.0);
  EXPECT_EQ(command.request(link::MessageType::move_j, 8, joints.bytes())->header.status, abb_status::outside_limits);
  link::PayloadWriter fast;
  fast.joints({0, 0, 0, 0, 30, 0});
  fast.f32(101.0);
  EXPECT_EQ(command.request(link::MessageType::move_j, 9, fast.bytes())->header.status, abb_status::bad_message);
  // A non-zero status in a request: −1.
  command.send_bytes(link::encode_frame(link::MessageType::ping, 10, 5));
  EXPECT_EQ(command.read()->header.status, abb_status::bad_message);
  // Injected unreachable target.
  cell.robot.refuse_next_move_unreachable();
  EXPECT_EQ(command.request(link::MessageType::move_l, 11, move_l_payload(pose, 100.0))->header.status,
            abb_status::unreachable);
  // Motors off: −6.
  cell.robot.set_motors_on(false);
  EXPECT_EQ(command.request(link::MessageType::move_l, 12, move_l_payload(pose, 100.0))->header.status,
            abb_status::motors_off);
}

TEST(AbbLinkServer, BadLengthIsAnsweredAndTheConnectionClosed) {
  Cell cell;
  AbbLinkTestClient command(cell.server.command_port());
  auto frame = link::encode_frame(link::MessageType::ping, 5, 0);
  frame[0] = 0xFF;
  frame[1] = 0x0F;  // length 4095 > 1020
  command.send_bytes(frame);
  const auto reply = command.read();
  ASSERT_TRUE(reply.has_value());
  EXPECT_EQ(reply->header.status, abb_status::bad_message);
  EXPECT_EQ(reply->header.sequence, 5u);
  EXPECT_TRUE(command.closed_by_peer(std::chrono::seconds(2)));
  // Bad version: the same.
  AbbLinkTestClient again(cell.server.command_port());
  auto versioned = link::encode_frame(link::MessageType::ping, 6, 0);
  versioned[6] = 2;
  again.send_bytes(versioned);
  EXPECT_EQ(again.read()->header.status, abb_status::bad_message);
  EXPECT_TRUE(again.closed_by_peer(std::chrono::seconds(2)));
}

TEST(AbbLinkServer, DroppedLinkStopsTheMoveWithoutMotionDone) {
  Cell cell;
  geometry::AbbPose target;
  {
    AbbLinkTestClient command(cell.server.command_port());
    target = current_pose(command);
    target.y_mm += 300.0;
    ASSERT_EQ(command.request(link::MessageType::move_l, 7, move_l_payload(target, 100.0))->header.status, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    cell.server.drop_links();
    EXPECT_TRUE(command.closed_by_peer(std::chrono::seconds(2)));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  AbbLinkTestClient command(cell.server.command_port());
  EXPECT_EQ(command.request(link::MessageType::ping, 1)->header.status, 0);
  const auto status = command.request(link::MessageType::status, 2);
  link::PayloadReader reader(status->payload.data(), status->payload.size());
  EXPECT_FALSE(drivers::RobotFlags::from_bits(reader.u32()).moving);
  EXPECT_EQ(reader.i32(), abb_status::stopped);
  EXPECT_FALSE(command.read(std::chrono::milliseconds(200)).has_value()) << "no MOTION_DONE after a drop";
}

TEST(AbbLinkServer, DelayedAndMissingRepliesAndALinkThatIsDown) {
  Cell cell;
  AbbLinkTestClient command(cell.server.command_port());
  cell.server.set_reply_delay_ms(300);
  const auto start = std::chrono::steady_clock::now();
  EXPECT_FALSE(command.request(link::MessageType::ping, 1, {}, std::chrono::milliseconds(100)).has_value());
  const auto late = command.read(std::chrono::seconds(2));
  ASSERT_TRUE(late.has_value());
  EXPECT_EQ(late->header.sequence, 1u);
  EXPECT_GE(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(290));
  cell.server.set_reply_delay_ms(0);
  cell.server.drop_next_replies(1);
  EXPECT_FALSE(command.request(link::MessageType::ping, 2, {}, std::chrono::milliseconds(300)).has_value());
  EXPECT_TRUE(command.request(link::MessageType::ping, 3).has_value());
  cell.server.set_link_down(true);
  EXPECT_TRUE(command.closed_by_peer(std::chrono::seconds(2)));
  AbbLinkTestClient refused(cell.server.command_port());
  EXPECT_TRUE(refused.closed_by_peer(std::chrono::seconds(2)));
  cell.server.set_link_down(false);
  AbbLinkTestClient back(cell.server.command_port());
  EXPECT_TRUE(back.request(link::MessageType::ping, 4).has_value());
}

TEST(AbbLinkServer, ASecondConnectionReplacesTheFirst) {
  Cell cell;
  AbbLinkTestClient first(cell.server.command_port());
  EXPECT_TRUE(first.request(link::MessageType::ping, 1).has_value());
  AbbLinkTestClient second(cell.server.command_port());
  EXPECT_TRUE(second.request(link::MessageType::ping, 2).has_value());
  EXPECT_TRUE(first.closed_by_peer(std::chrono::seconds(2)));
}

}  // namespace
}  // namespace scancell::simulators
