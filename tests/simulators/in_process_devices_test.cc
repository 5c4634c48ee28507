// The in-process devices (simulators/in_process_devices.h) against the drivers' interfaces: the same calls a
// job makes — the robot and the axes are drivers/abb and drivers/modbus over in-memory transports, checked
// side by side with the same drivers against scancell-sim's servers — frames rendered by the world, and the
// faults seen as the real drivers show them, in bounded time.
#include <future>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "drivers/abb/abb_robot.h"
#include "drivers/device_error.h"
#include "drivers/modbus/modbus_axis.h"
#include "simulators/in_process_devices.h"
#include "simulators/simulated_cell.h"
#include "testing_scene.h"

namespace scancell::simulators {
namespace {

using namespace std::chrono_literals;
using drivers::DeviceError;
using drivers::DeviceErrorKind;
using drivers::DeviceState;

constexpr double kTimeScale = 20.0;

drivers::Deadline soon() { return drivers::deadline_in(3s); }

geometry::Isometry3 shifted(geometry::Isometry3 pose, double dx_mm, double dz_mm) {
  pose.translation().x() += dx_mm;
  pose.translation().z() += dz_mm;
  return pose;
}

// How long (host seconds) a call took to throw, and the error it threw.
template <typename Call>
std::pair<double, DeviceError> time_to_throw(Call&& call) {
  const double start = drivers::host_monotonic_s();
  try {
    call();
  } catch (const DeviceError& error) {
    return {drivers::host_monotonic_s() - start, error};
  }
  ADD_FAILURE() << "no DeviceError";
  return {0.0, DeviceError("none", DeviceErrorKind::protocol, "none")};
}

struct InProcessCellTest : ::testing::Test {
  std::shared_ptr<InProcessCell> cell = InProcessCell::create(testing::quiet_scene(), kTimeScale);
};

TEST_F(InProcessCellTest, RobotMoveIsAnsweredAtOnceThenWaitedForAndEndsAtTheTarget) {
  auto robot = cell->make_robot("robot");
  EXPECT_EQ(robot->state(), DeviceState::disconnected);
  EXPECT_THROW(robot->get_pose(soon()), DeviceError);
  robot->connect(soon());
  EXPECT_EQ(robot->state(), DeviceState::ready);
  EXPECT_NE(robot->info(soon()).find("robot_type=IRB 4400/60"), std::string::npos);
  const drivers::RobotSample start = robot->get_pose(soon());
  const geometry::Isometry3 target = shifted(start.base_from_flange, 100.0, -50.0);
  const drivers::MoveId move = robot->move_linear(target, 20.0, soon());
  const double accepted_s = drivers::host_monotonic_s();
  EXPECT_EQ(robot->state(), DeviceState::busy);  // until waited for
  const drivers::RobotMoveResult result = robot->wait_move(move, soon());
  EXPECT_TRUE(result.reached);
  // Answered at once: the call returned well before the move ended (5.6 s of world time, 0.28 s here).
  EXPECT_LT(accepted_s, result.end.time_s);
  EXPECT_LT((result.end.base_from_flange.translation() - target.translation()).norm(), 1e-6);
  // 112 mm at 20 mm/s with ramps, stamped on the host clock.
  const double duration_world_s = (result.end.time_s - start.time_s) * kTimeScale;
  EXPECT_GT(duration_world_s, 112.0 / 20.0);
  EXPECT_LT(duration_world_s, 6.5);
  const drivers::RobotStatus status = robot->status(soon());
  EXPECT_FALSE(status.flags.moving);
  EXPECT_TRUE(status.flags.in_position);
  // The truth agrees (quiet scene: no repeatability error).
  EXPECT_LT(
      (cell->world().robot().true_base_from_flange(cell->clock().now_s()).translation() - target.translation()).norm(),
      1e-6);
}

TEST(InProcessCell, RobotStopEndsTheMoveUnreachedAndTheStreamHasMonotonicSamplesAt250Hz) {
  // At the socket e2e tests' time scale: the simulated controller stamps a sample when it reads the pose, and
  // at 20× its 4 ms period would be 0.2 ms of wall time, which a loaded machine's io thread does not keep.
  constexpr double kStreamTimeScale = 4.0;
  auto cell = InProcessCell::create(testing::quiet_scene(), kStreamTimeScale);
  auto robot = cell->make_robot("robot");
  robot->connect(soon());
  robot->start_pose_stream(4, soon());
  const drivers::RobotSample start = robot->get_pose(soon());
  const drivers::MoveId move = robot->move_linear(shifted(start.base_from_flange, 300.0, 0.0), 100.0, soon());
  std::this_thread::sleep_for(250ms);  // 1 s of world time
  robot->stop(soon());
  const drivers::RobotMoveResult result = robot->wait_move(move, soon());
  EXPECT_FALSE(result.reached);
  EXPECT_EQ(robot->status(soon()).last_move_status, abb_status::stopped);
  const double travelled = (result.end.base_from_flange.translation() - start.base_from_flange.translation()).norm();
  EXPECT_GT(travelled, 20.0);
  EXPECT_LT(travelled, 250.0);
  const auto samples = robot->pose_samples(start.time_s, drivers::host_monotonic_s());
  ASSERT_GT(samples.size(), 100u);
  for (std::size_t i = 1; i < samples.size(); ++i) {
    ASSERT_GT(samples[i].time_s, samples[i - 1].time_s);
    ASSERT_GT(samples[i].controller_time_s, samples[i - 1].controller_time_s);
    ASSERT_EQ(samples[i].sequence, samples[i - 1].sequence + 1);
  }
  // The rate in the controller's time (the world's, 25 ppm off): the host stamps are the driver's clock
  // mapping, which in the first second of a link has not yet estimated the world clock's rate.
  const double world_span_s = samples.back().controller_time_s - samples.front().controller_time_s;
  EXPECT_NEAR((samples.size() - 1) / world_span_s, 250.0, 10.0);
  robot->stop_pose_stream(soon());
}

TEST_F(InProcessCellTest, RobotRefusalsCarryTheControllersStatus) {
  auto robot = cell->make_robot("robot");
  robot->connect(soon());
  const geometry::Isometry3 here = robot->get_pose(soon()).base_from_flange;
  ASSERT_EQ(cell->apply_fault("robot", "unreachable_target"), "");
  auto [seconds, error] = time_to_throw([&] { robot->move_linear(shifted(here, 10.0, 0.0), 100.0, soon()); });
  EXPECT_EQ(error.kind(), DeviceErrorKind::refused);
  EXPECT_EQ(error.code(), abb_status::unreachable);
  ASSERT_EQ(cell->apply_fault("robot", "motors_off"), "");
  EXPECT_EQ(time_to_throw([&] { robot->move_linear(shifted(here, 10.0, 0.0), 100.0, soon()); }).second.code(),
            abb_status::motors_off);
  ASSERT_EQ(cell->apply_fault("robot", "motors_on"), "");
  EXPECT_EQ(time_to_throw([&] { robot->move_linear(here, 5000.0, soon()); }).second.kind(), DeviceErrorKind::refused);
  ASSERT_EQ(cell->apply_fault("robot", "controller_error", {{"rapid_error", 50024}}), "");
  const drivers::MoveId move = robot->move_linear(shifted(here, 50.0, 0.0), 100.0, soon());
  auto failed = time_to_throw([&] { robot->wait_move(move, soon()); }).second;
  EXPECT_EQ(failed.kind(), DeviceErrorKind::motion_failed);
  EXPECT_EQ(failed.code(), abb_status::controller_error);
  EXPECT_NE(std::string(failed.what()).find("RAPID error 50024"), std::string::npos);
}

TEST_F(InProcessCellTest, DroppedRobotLinkEndsTheMoveWithLinkLostAtOnceStopsTheRobotAndReconnects) {
  auto robot = cell->make_robot("robot");
  robot->connect(soon());
  const geometry::Isometry3 here = robot->get_pose(soon()).base_from_flange;
  const drivers::MoveId move = robot->move_linear(shifted(here, 400.0, 0.0), 100.0, soon());
  std::thread dropper([&] {
    std::this_thread::sleep_for(30ms);
    cell->apply_fault("robot", "link_down");
  });
  auto [seconds, error] = time_to_throw([&] { robot->wait_move(move, drivers::deadline_in(10s)); });
  dropper.join();
  EXPECT_EQ(error.kind(), DeviceErrorKind::link_lost);
  EXPECT_EQ(error.device(), "robot");
  EXPECT_LT(seconds, 0.03 + 0.1);  // bounded: the drop is seen within the wait's 20 ms slices
  // drivers/abb reconnects in the background after a dropped link (AbbRobotOptions::reconnect).
  EXPECT_EQ(robot->state(), DeviceState::connecting);
  // The controller stops a move whose link dropped.
  std::this_thread::sleep_for(100ms);
  EXPECT_FALSE(cell->world().robot().moving(cell->clock().now_s()));
  EXPECT_EQ(time_to_throw([&] { robot->connect(soon()); }).second.kind(), DeviceErrorKind::link_lost);
  ASSERT_EQ(cell->apply_fault("robot", "link_up"), "");
  robot->connect(soon());
  EXPECT_EQ(robot->state(), DeviceState::ready);
  EXPECT_EQ(robot->status(soon()).last_move_status, abb_status::stopped);
  const geometry::Isometry3 stopped_at = robot->get_pose(soon()).base_from_flange;
  EXPECT_TRUE(robot->wait_move(robot->move_linear(shifted(stopped_at, -20.0, 0.0), 100.0, soon()), soon()).reached);
}

TEST_F(InProcessCellTest, DelayedAndMissingRepliesTimeOutAtTheDeadline) {
  auto robot = cell->make_robot("robot");
  robot->connect(soon());
  ASSERT_EQ(cell->apply_fault("robot", "drop_replies", {{"count", 1}}), "");
  auto [seconds, error] = time_to_throw([&] { robot->status(drivers::deadline_in(200ms)); });
  EXPECT_EQ(error.kind(), DeviceErrorKind::timeout);
  EXPECT_NEAR(seconds, 0.2, 0.05);
  ASSERT_EQ(cell->apply_fault("robot", "reply_delay", {{"ms", 300}}), "");
  EXPECT_EQ(time_to_throw([&] { robot->status(drivers::deadline_in(100ms)); }).second.kind(), DeviceErrorKind::timeout);
  EXPECT_NO_THROW(robot->status(drivers::deadline_in(1s)));
}

TEST_F(InProcessCellTest, TurntableMovesToTheAngleTheWorldShowsAndStopStopsIt) {
  auto table = cell->make_turntable("turntable");
  table->connect(soon());
  EXPECT_EQ(table->kind(), drivers::AxisKind::rotary);
  const drivers::AxisMoveResult result = table->move_to(30.0, 60.0, soon());
  EXPECT_TRUE(result.reached);
  EXPECT_NEAR(result.position, 30.0, 1e-3);
  EXPECT_NEAR(table->status(soon()).position, 30.0, 1e-3);
  // The world's table turned by the commanded angle (the scene's gear error is a few thousandths of a degree).
  EXPECT_NEAR(geometry::degrees_from_radians(cell->world().table_angle_rad(cell->clock().now_s())), 30.0, 0.02);
  // A stop while the move is waited for: the wait returns unreached.
  const drivers::MoveId move = table->start_move(180.0, 30.0, soon());
  auto waiting = std::async(std::launch::async, [&] { return table->wait_move(move, soon()); });
  std::this_thread::sleep_for(50ms);
  table->stop(soon());
  const drivers::AxisMoveResult stopped = waiting.get();
  EXPECT_FALSE(stopped.reached);
  std::this_thread::sleep_for(20ms);
  EXPECT_FALSE(cell->world().turntable().running(cell->clock().now_s()));
  EXPECT_GT(stopped.position, 30.0);
  EXPECT_LT(stopped.position, 180.0);
}

TEST_F(InProcessCellTest, AxisAlarmIsReportedWithItsMeaningAndMovesNeedHomingAfterTheClear) {
  auto stage = cell->make_stage("stage");
  stage->connect(soon());
  EXPECT_EQ(stage->kind(), drivers::AxisKind::linear);
  const drivers::MoveId move = stage->start_move(20.0, 5.0, soon());
  std::this_thread::sleep_for(20ms);
  ASSERT_EQ(cell->apply_fault("stage", "alarm", {{"code", 1}}), "");
  auto error = time_to_throw([&] { stage->wait_move(move, soon()); }).second;
  EXPECT_EQ(error.kind(), DeviceErrorKind::alarm);
  EXPECT_NE(std::string(error.what()).find("over-current"), std::string::npos);
  EXPECT_EQ(stage->state(), DeviceState::fault);
  const drivers::AxisStatus status = stage->status(soon());
  EXPECT_TRUE(status.fault);
  EXPECT_EQ(status.alarm_text, "over-current");
  stage->clear_alarm(soon());
  EXPECT_EQ(time_to_throw([&] { stage->start_move(10.0, 5.0, soon()); }).second.kind(), DeviceErrorKind::refused);
  stage->home(drivers::deadline_in(10s));
  EXPECT_TRUE(stage->move_to(4.0, 5.0, soon()).reached);
  EXPECT_NEAR(stage->status(soon()).position, 4.0, 1e-3);
}

TEST_F(InProcessCellTest, AxisLinkDownFailsTheMoveWithLinkLostAndTheAbandonedMoveIsStoppedWhenItIsBack) {
  auto table = cell->make_turntable("turntable");
  table->connect(soon());
  const drivers::MoveId move = table->start_move(300.0, 20.0, soon());
  ASSERT_EQ(cell->apply_fault("turntable", "link_down"), "");
  auto [seconds, error] = time_to_throw([&] { table->wait_move(move, drivers::deadline_in(10s)); });
  EXPECT_EQ(error.kind(), DeviceErrorKind::link_lost);
  EXPECT_EQ(error.device(), "turntable");
  EXPECT_LT(seconds, 0.5);
  EXPECT_EQ(table->state(), DeviceState::fault);
  // A Modbus drive does not notice a lost TCP link: it keeps turning.
  EXPECT_TRUE(cell->world().turntable().running(cell->clock().now_s()));
  ASSERT_EQ(cell->apply_fault("turntable", "link_up"), "");
  // The next request reopens the link and quick-stops the abandoned move first.
  const drivers::AxisStatus status = table->status(soon());
  EXPECT_EQ(table->state(), DeviceState::ready);
  std::this_thread::sleep_for(20ms);
  EXPECT_FALSE(cell->world().turntable().running(cell->clock().now_s()));
  EXPECT_LT(status.position, 300.0);
  // A momentary drop is bridged by the reopen, as the Modbus driver's retries bridge it.
  ASSERT_EQ(cell->apply_fault("turntable", "drop_link"), "");
  EXPECT_TRUE(table->move_to(0.0, 60.0, soon()).reached);
}

// Issue 15's "malformed reply" row, in-process: the link's corrupt_replies fault gives the driver what
// libmodbus makes of the TCP server's malformed bytes (corrupt_reply.h), after the drive carried the request
// out. Defaults of the in-process axis: 2 retries, 100-ms response timeout.
TEST_F(InProcessCellTest, MalformedAxisRepliesAreRetriedThenFailBoundedAndBadParametersAreNamed) {
  auto table = cell->make_turntable("turntable");
  table->connect(soon());
  ASSERT_EQ(cell->apply_fault("turntable", "corrupt_replies", {{"form", "function_code"}}), "");  // count 1
  EXPECT_TRUE(table->status(soon()).enabled);
  ASSERT_EQ(cell->apply_fault("turntable", "corrupt_replies", {{"count", 3}, {"form", "byte_count"}}), "");
  auto [seconds, error] = time_to_throw([&] { table->status(soon()); });
  EXPECT_EQ(error.kind(), DeviceErrorKind::protocol);
  EXPECT_NE(std::string(error.what()).find("Invalid data (after 2 retries)"), std::string::npos) << error.what();
  EXPECT_LT(seconds, 0.05);
  EXPECT_EQ(table->state(), DeviceState::ready);
  EXPECT_TRUE(table->status(soon()).enabled);
  // Cut off by a close: a lost link, reopened for the next request.
  ASSERT_EQ(cell->apply_fault("turntable", "corrupt_replies", {{"count", 3}, {"form", "truncated_then_close"}}), "");
  EXPECT_EQ(time_to_throw([&] { table->status(soon()); }).second.kind(), DeviceErrorKind::link_lost);
  EXPECT_TRUE(table->status(soon()).enabled);
  // A cut FC06 echo (the quick stop's writes) is waited out: 3 × 100 ms.
  ASSERT_EQ(cell->apply_fault("turntable", "corrupt_replies", {{"count", 3}, {"form", "byte_count"}}), "");
  auto [stop_seconds, stop_error] = time_to_throw([&] { table->stop(soon()); });
  EXPECT_EQ(stop_error.kind(), DeviceErrorKind::timeout);
  EXPECT_GT(stop_seconds, 0.25);
  EXPECT_LT(stop_seconds, 0.5);
  // Not seen by libmodbus, so not by the driver either.
  ASSERT_EQ(cell->apply_fault("turntable", "corrupt_replies", {{"count", 2}, {"form", "mbap_length"}}), "");
  EXPECT_TRUE(table->status(soon()).enabled);

  // During a move: the status poll's replies malformed past the retries fail the wait, the drive is stopped.
  const drivers::MoveId move = table->start_move(300.0, 20.0, soon());
  std::this_thread::sleep_for(30ms);
  ASSERT_EQ(cell->apply_fault("turntable", "corrupt_replies", {{"count", 3}, {"form", "transaction_id"}}), "");
  auto [move_seconds, move_error] = time_to_throw([&] { table->wait_move(move, drivers::deadline_in(10s)); });
  EXPECT_EQ(move_error.kind(), DeviceErrorKind::protocol);
  EXPECT_LT(move_seconds, 0.05);
  std::this_thread::sleep_for(50ms);  // the quick stop's ramp at time scale 20
  EXPECT_FALSE(cell->world().turntable().running(cell->clock().now_s()));
  EXPECT_EQ(table->state(), DeviceState::ready);
  EXPECT_TRUE(table->move_to(0.0, 60.0, soon()).reached);

  // Bad parameters are refused with their name.
  EXPECT_NE(cell->apply_fault("turntable", "corrupt_replies", {{"form", "garbled"}}).find("'form' must be one of"),
            std::string::npos);
  EXPECT_NE(cell->apply_fault("turntable", "corrupt_replies", {{"form", 3}}).find("'form' must be a string"),
            std::string::npos);
  EXPECT_NE(cell->apply_fault("turntable", "corrupt_replies", {{"count", -1}}).find("'count' must be a whole number"),
            std::string::npos);
  EXPECT_NE(cell->apply_fault("turntable", "corrupt_replies", {{"count", 1.5}}).find("'count' must be a whole number"),
            std::string::npos);
  EXPECT_NE(cell->apply_fault("stage", "corrupt_replies", {{"count", "2"}}).find("'count' must be a number"),
            std::string::npos);
  EXPECT_TRUE(table->status(soon()).enabled);  // none of those was applied
}

TEST_F(InProcessCellTest, TriggeredFrameIsTheWorldRenderedAtItsMidExposure) {
  auto robot = cell->make_robot("robot");
  auto camera = cell->make_camera("camera");
  robot->connect(soon());
  camera->connect(soon());
  World& world = cell->world();
  const auto joints = world.joints_to_look_at(
      world.base_from_object(testing::object_index(world.scene(), "fixed_sphere"), 0.0).translation(), 5.0, -8.0,
      cell->clock().now_s());
  ASSERT_TRUE(joints);
  ASSERT_TRUE(robot->wait_move(robot->move_joints(*joints, 100.0, soon()), drivers::deadline_in(10s)).reached);
  drivers::CameraSettings settings;
  settings.trigger_mode = drivers::TriggerMode::software;
  settings.exposure_us = 2000.0;
  settings.pixel_format = drivers::PixelFormat::mono16;
  const drivers::CameraConfigureReport report = camera->configure(settings, soon());
  EXPECT_EQ(report.applied.pixel_format, drivers::PixelFormat::mono8);
  ASSERT_EQ(report.warnings.size(), 1u);
  EXPECT_NE(report.warnings[0].find("PixelFormat"), std::string::npos);
  EXPECT_THROW(camera->trigger_frame(soon()), DeviceError);  // not streaming
  camera->set_output(drivers::CameraOutput::laser, true, soon());
  camera->start_stream(soon());
  const double before = drivers::host_monotonic_s();
  const drivers::Frame frame = camera->trigger_frame(soon());
  EXPECT_GT(frame.mid_exposure_time_s, before);
  EXPECT_LT(frame.mid_exposure_time_s, drivers::host_monotonic_s());
  EXPECT_EQ(frame.width, 1280);
  EXPECT_EQ(frame.height, 1024);
  EXPECT_EQ(frame.exposure_us, 2000.0);
  // The same world, rendered again at that mid-exposure time, gives the same picture (quiet scene).
  std::vector<std::uint8_t> again(frame.pixels.size(), 0);
  FrameExposure exposure;
  exposure.exposure_us = 2000.0;
  world.render(cell->world_time_s(frame.mid_exposure_time_s), exposure, ImageView{again.data(), 1280, 1024, 0, 0});
  EXPECT_EQ(again, frame.pixels);
  EXPECT_GT(testing::row_peaks(frame.pixels, 1280, 1024).size(), 50u);  // the stripe on the sphere
  // Laser off, nothing lit.
  camera->set_output(drivers::CameraOutput::laser, false, soon());
  EXPECT_TRUE(testing::row_peaks(camera->trigger_frame(soon()).pixels, 1280, 1024).empty());
  EXPECT_EQ(camera->statistics().frames_delivered, 2u);
}

TEST_F(InProcessCellTest, FreeRunStreamsAtTheFrameRateAndPacketLossShowsAsIncompleteFrames) {
  auto camera = cell->make_camera("camera");
  camera->connect(soon());
  drivers::CameraSettings settings;
  settings.width = 320;
  settings.height = 256;
  settings.frame_rate_hz = 100.0;  // world: 2000 frames per wall second at time scale 20 would be too many
  camera->configure(settings, soon());
  camera->start_stream(soon());
  std::vector<drivers::Frame> frames;
  while (frames.size() < 20) {
    auto frame = camera->wait_frame(soon());
    ASSERT_TRUE(frame);
    frames.push_back(std::move(*frame));
  }
  for (std::size_t i = 1; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i].frame_index, frames[i - 1].frame_index + 1);
    EXPECT_GT(frames[i].mid_exposure_time_s, frames[i - 1].mid_exposure_time_s);
  }
  // 1 packet in 200 lost: a 320×256 frame is 57 packets of 1500 bytes, so ~25 % come incomplete.
  ASSERT_EQ(cell->apply_fault("camera", "packet_loss", {{"ratio", 0.005}, {"seed", 7}}), "");
  const drivers::CameraStatistics before = camera->statistics();
  for (int i = 0; i < 100; ++i) ASSERT_TRUE(camera->wait_frame(soon()));
  const drivers::CameraStatistics after = camera->statistics();
  const double incomplete = after.frames_incomplete - before.frames_incomplete;
  const double complete = after.frames_delivered - before.frames_delivered;
  EXPECT_GT(incomplete, 0.1 * (incomplete + complete));
  EXPECT_LT(incomplete, 0.45 * (incomplete + complete));
  camera->stop_stream(soon());
  EXPECT_FALSE(camera->streaming());
}

TEST_F(InProcessCellTest, CameraThatDisappearsWhileStreamingGivesLinkLostAndComesBackOnConnect) {
  auto camera = cell->make_camera("camera");
  camera->connect(soon());
  drivers::CameraSettings settings;
  settings.width = 320;
  settings.height = 256;
  settings.frame_rate_hz = 50.0;
  camera->configure(settings, soon());
  camera->start_stream(soon());
  ASSERT_TRUE(camera->wait_frame(soon()));
  ASSERT_EQ(cell->apply_fault("camera", "disappear"), "");
  auto [seconds, error] = time_to_throw([&] {
    while (camera->wait_frame(drivers::deadline_in(5s))) {
    }
  });
  EXPECT_EQ(error.kind(), DeviceErrorKind::link_lost);
  EXPECT_LT(seconds, 0.2);
  EXPECT_EQ(camera->state(), DeviceState::fault);
  camera->stop_stream(soon());  // does not throw on a lost link
  EXPECT_EQ(time_to_throw([&] { camera->connect(soon()); }).second.kind(), DeviceErrorKind::link_lost);
  ASSERT_EQ(cell->apply_fault("camera", "reappear"), "");
  camera->connect(soon());
  camera->start_stream(soon());
  EXPECT_TRUE(camera->wait_frame(soon()));
}

TEST(InProcessDrivers, RegisteredAsSimulatedTheyShareOneWorldAndRefuseBadSettings) {
  drivers::DriverRegistry registry;
  auto cell = std::make_shared<std::shared_ptr<InProcessCell>>();
  register_simulated_drivers(registry, cell);
  const nlohmann::json simulated = {{"driver", "simulated"}, {"time_scale", 10.0}};
  auto robot = registry.make_robot("robot", simulated);
  auto table = registry.make_axis("turntable", simulated);
  auto stage = registry.make_axis("stage", {{"time_scale", 10.0}});  // a missing driver means simulated
  auto camera = registry.make_camera("camera", simulated);
  ASSERT_TRUE(*cell);
  EXPECT_EQ((*cell)->clock().time_scale(), 10.0);
  EXPECT_EQ(table->kind(), drivers::AxisKind::rotary);
  EXPECT_EQ(stage->kind(), drivers::AxisKind::linear);
  // One world: what the robot does is what the shared world's robot does.
  robot->connect(soon());
  const geometry::Isometry3 here = robot->get_pose(soon()).base_from_flange;
  robot->wait_move(robot->move_linear(shifted(here, 10.0, 0.0), 100.0, soon()), soon());
  EXPECT_NEAR((*cell)->world().robot().sample((*cell)->clock().now_s()).pose.x_mm, here.translation().x() + 10.0, 1e-3);
  EXPECT_THROW(registry.make_axis("stage", {{"time_scale", 5.0}}), std::invalid_argument);
  EXPECT_THROW(registry.make_robot("robot", {{"driver", "simulated"}, {"time_scale", 10.0}, {"max_speed", 1}}),
               std::invalid_argument);
  EXPECT_THROW(registry.make_axis("gripper", simulated), std::invalid_argument);
  EXPECT_THROW(registry.make_camera("camera", {{"driver", "simulated"}, {"time_scale", 10.0}, {"queue_frames", 0}}),
               std::invalid_argument);
}

// The same calls through the real drivers against scancell-sim's servers and through the in-process
// devices give the same outcomes.
TEST(InProcessDrivers, BehaveAsTheSocketDriversDoAgainstTheSimulatedCell) {
  CellOptions options;
  options.scene = testing::quiet_scene();
  options.scene.time_scale = kTimeScale;
  options.abb_command_port = 0;
  options.abb_stream_port = 0;
  options.turntable_port = 0;
  options.stage_port = 0;
  options.control_port = 0;
  options.camera = false;
  SimulatedCell sockets(options);
  const nlohmann::json ports = sockets.ports();
  drivers::abb::AbbRobotOptions abb;
  abb.host = "127.0.0.1";
  abb.command_port = ports["abb_command"].get<std::uint16_t>();
  abb.stream_port = ports["abb_stream"].get<std::uint16_t>();
  drivers::modbus::ModbusAxisOptions modbus;
  modbus.host = "127.0.0.1";
  modbus.port = ports["turntable_modbus"].get<std::uint16_t>();
  modbus.gear_ratio = options.scene.turntable.gear_ratio;
  drivers::abb::AbbRobot socket_robot("robot", abb);
  drivers::modbus::ModbusAxis socket_table("turntable", modbus);
  auto cell = InProcessCell::create(options.scene, kTimeScale);
  auto robot = cell->make_robot("robot");
  auto table = cell->make_turntable("turntable");

  struct Outcome {
    bool reached = false;
    Eigen::Vector3d end_mm;
    int refusal_code = 0;
    bool stopped_unreached = false;
    double table_deg = 0.0;
    int alarm_code = 0;
    DeviceErrorKind malformed_error = DeviceErrorKind::timeout;
    bool answered_after_malformed = false;
  };
  auto run = [](drivers::Robot& robot, drivers::Axis& table, auto&& fault) {
    Outcome outcome;
    robot.connect(soon());
    table.connect(soon());
    const geometry::Isometry3 here = robot.get_pose(soon()).base_from_flange;
    const auto result = robot.wait_move(robot.move_linear(shifted(here, 80.0, -40.0), 200.0, soon()), soon());
    outcome.reached = result.reached;
    outcome.end_mm = robot.get_pose(soon()).base_from_flange.translation() - here.translation();
    fault("robot", "unreachable_target");
    try {
      robot.move_linear(here, 100.0, soon());
    } catch (const DeviceError& error) {
      outcome.refusal_code = error.code();
    }
    const drivers::MoveId move = robot.move_linear(here, 20.0, soon());
    std::this_thread::sleep_for(20ms);
    robot.stop(soon());
    outcome.stopped_unreached = !robot.wait_move(move, soon()).reached;
    outcome.table_deg = table.move_to(45.0, 60.0, soon()).position;
    // Malformed replies past the retries (2): the protocol error, then the next request is answered.
    fault("turntable", "corrupt_replies", {{"count", 3}, {"form", "function_code"}});
    try {
      table.status(soon());
    } catch (const DeviceError& error) {
      outcome.malformed_error = error.kind();
    }
    outcome.answered_after_malformed = table.status(soon()).enabled;
    fault("turntable", "alarm");
    outcome.alarm_code = table.status(soon()).alarm_code;
    return outcome;
  };
  const Outcome over_sockets =
      run(socket_robot, socket_table,
          [&](const char* device, const char* kind, const nlohmann::json& parameters = nlohmann::json::object()) {
            FaultEvent fault;
            fault.device = device;
            fault.kind = kind;
            fault.parameters = parameters;
            ASSERT_EQ(sockets.apply_fault(fault), "");
          });
  const Outcome in_process =
      run(*robot, *table,
          [&](const char* device, const char* kind, const nlohmann::json& parameters = nlohmann::json::object()) {
            ASSERT_EQ(cell->apply_fault(device, kind, parameters), "");
          });
  EXPECT_EQ(over_sockets.reached, in_process.reached);
  // The link carries poses as 32-bit floats.
  EXPECT_LT((over_sockets.end_mm - in_process.end_mm).norm(), 0.01);
  EXPECT_LT((in_process.end_mm - Eigen::Vector3d(80.0, 0.0, -40.0)).norm(), 1e-6);
  EXPECT_EQ(over_sockets.refusal_code, abb_status::unreachable);
  EXPECT_EQ(in_process.refusal_code, abb_status::unreachable);
  EXPECT_TRUE(over_sockets.stopped_unreached);
  EXPECT_TRUE(in_process.stopped_unreached);
  EXPECT_NEAR(over_sockets.table_deg, 45.0, 1e-3);
  EXPECT_NEAR(in_process.table_deg, 45.0, 1e-3);
  EXPECT_EQ(over_sockets.malformed_error, DeviceErrorKind::protocol);
  EXPECT_EQ(in_process.malformed_error, DeviceErrorKind::protocol);
  EXPECT_TRUE(over_sockets.answered_after_malformed);
  EXPECT_TRUE(in_process.answered_after_malformed);
  EXPECT_EQ(over_sockets.alarm_code, 1);
  EXPECT_EQ(in_process.alarm_code, 1);
  // The socket cell refuses bad parameters with their name too (from the command line they come as text).
  FaultEvent bad;
  bad.device = "turntable";
  bad.kind = "corrupt_replies";
  bad.parameters = {{"count", "2"}, {"form", "garbled"}};
  EXPECT_NE(sockets.apply_fault(bad).find("'form' must be one of transaction_id"), std::string::npos);
  bad.parameters = {{"count", "-3"}};
  EXPECT_NE(sockets.apply_fault(bad).find("'count' must be a whole number"), std::string::npos);
  socket_robot.disconnect();
  socket_table.disconnect();
}

}  // namespace
}  // namespace scancell::simulators
