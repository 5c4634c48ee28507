#include "drivers/camera_frame_path.h"

#include <thread>

#include <gtest/gtest.h>

#include "drivers/device_error.h"

namespace scancell::drivers {
namespace {

using namespace std::chrono_literals;

// A frame as a transport would hand it over: 4×2 Mono8, stamped `camera_time_s`, arrived at `receive_s`.
struct Received {
  std::vector<std::uint8_t> pixels = std::vector<std::uint8_t>(8, 7);
  ReceivedFrame frame;
  Received(std::uint64_t id, double camera_time_s, double receive_s, bool complete = true) {
    frame.complete = complete;
    frame.raw_frame_id = id;
    frame.pixel_format = PixelFormat::mono8;
    frame.width = 4;
    frame.height = 2;
    frame.camera_time_s = camera_time_s;
    frame.receive_time_s = receive_s;
    frame.exposure_us = 2000.0;
    frame.data = pixels.data();
    frame.size_bytes = pixels.size();
  }
};

// A connected path with a stream begun.
struct ConnectedPath : CameraFramePath {
  explicit ConnectedPath(int queue_frames = 8)
      : CameraFramePath("camera", CameraFramePathOptions{queue_frames, {}, TimestampMark::exposure_start}) {
    set_connected(true);
    begin_stream();
  }
};

TEST(CameraFramePath, UnwrapsSixteenBitIdsAndCountsGapsLateAndIncompleteFrames) {
  ConnectedPath path(100);
  double t = 10.0;
  auto next = [&] { return t += 0.01; };
  for (const std::uint64_t id : {65533u, 65534u, 65535u, 1u, 2u, 5u}) {
    const double stamp = next();
    path.deliver(Received(id, stamp, stamp + 100.0).frame);
  }
  path.deliver(Received(4, t, t + 100.0).frame);  // finished late: not lost after all, still delivered
  double stamp = next();
  path.deliver(Received(6, stamp, stamp + 100.0, false).frame);  // packets missing
  stamp = next();
  path.deliver(Received(0, stamp, stamp + 100.0, false).frame);  // no leader: no id
  stamp = next();
  Received unknown(7, stamp, stamp + 100.0);
  unknown.frame.pixel_format.reset();
  path.deliver(unknown.frame);
  const CameraStatistics statistics = path.statistics();
  EXPECT_EQ(statistics.frames_delivered, 7u);
  EXPECT_EQ(statistics.frames_lost, 1u);  // 3 of 3 and 4 skipped, 4 came late
  EXPECT_EQ(statistics.frames_incomplete, 3u);
  std::vector<std::uint64_t> ids;
  while (auto frame = path.wait(deadline_in(0ms))) ids.push_back(frame->camera_frame_id);
  EXPECT_EQ(ids, (std::vector<std::uint64_t>{65533, 65534, 65535, 65536, 65537, 65540, 65539}));
}

TEST(CameraFramePath, FullQueueDropsTheOldestFrame) {
  ConnectedPath path(2);
  for (std::uint64_t id = 1; id <= 3; ++id) path.deliver(Received(id, static_cast<double>(id), 100.0 + id).frame);
  EXPECT_EQ(path.statistics().frames_dropped, 1u);
  EXPECT_EQ(path.wait(deadline_in(0ms))->camera_frame_id, 2u);
  EXPECT_EQ(path.wait(deadline_in(0ms))->frame_index, 2u);
  EXPECT_FALSE(path.wait(deadline_in(0ms)));
}

TEST(CameraFramePath, MidExposureIsTheMappedStampPlusHalfTheExposureOnTheCamerasClock) {
  ConnectedPath path(32);
  // The camera's clock 1000 s ahead of the host; each frame arrives 0.3 ms after its exposure ended, one
  // 0.1 ms later (the envelope ignores it).
  for (int i = 0; i < 20; ++i) {
    const double start_camera_s = 1000.0 + 0.04 * i;
    const double delay_s = i == 5 ? 0.0004 : 0.0003;
    path.deliver(
        Received(static_cast<std::uint64_t>(i + 1), start_camera_s, start_camera_s - 1000.0 + 0.002 + delay_s).frame);
  }
  for (int i = 0; i < 20; ++i) {
    const Frame frame = *path.wait(deadline_in(0ms));
    EXPECT_NEAR(frame.mid_exposure_time_s, 0.04 * i + 0.001 + 0.0003, 1e-9) << i;
  }
}

TEST(CameraFramePath, ALostCameraOrADisconnectEndsAWaitAtOnce) {
  ConnectedPath path;
  std::thread loser([&] {
    std::this_thread::sleep_for(50ms);
    path.mark_lost("the control channel does not answer");
  });
  const auto start = HostClock::now();
  try {
    path.wait(deadline_in(10s));
    ADD_FAILURE() << "no throw";
  } catch (const DeviceError& error) {
    EXPECT_EQ(error.kind(), DeviceErrorKind::link_lost);
    EXPECT_NE(std::string(error.what()).find("does not answer"), std::string::npos);
  }
  EXPECT_LT(HostClock::now() - start, 5s);
  loser.join();
  path.set_connected(true);  // opened again: the loss is forgotten
  EXPECT_FALSE(path.lost_reason());
  path.set_connected(false);
  try {
    path.wait(deadline_in(0ms));
    ADD_FAILURE() << "no throw";
  } catch (const DeviceError& error) {
    EXPECT_EQ(error.kind(), DeviceErrorKind::not_connected);
  }
}

TEST(FramesSkipped, UnwrapsSixteenBitIds) {
  EXPECT_EQ(frames_skipped(5, 6), 0u);
  EXPECT_EQ(frames_skipped(5, 8), 2u);
  EXPECT_EQ(frames_skipped(65535, 1), 0u);  // GigE Vision 1.x skips 0 on wrap
  EXPECT_EQ(frames_skipped(65534, 2), 2u);
  EXPECT_EQ(frames_skipped(70000, 70003), 2u);  // 64-bit ids
  // A frame finished out of order is late, not a wrap; a wrap is not late.
  EXPECT_TRUE(is_late_frame(101, 100));
  EXPECT_TRUE(is_late_frame(101, 101));
  EXPECT_TRUE(is_late_frame(2, 65535));
  EXPECT_FALSE(is_late_frame(65535, 1));
  EXPECT_FALSE(is_late_frame(100, 101));
  EXPECT_TRUE(is_late_frame(70003, 70001));
}

}  // namespace
}  // namespace scancell::drivers
