#pragma once
// The frame path every camera driver shares, from a received frame to the caller's queue (gige-camera.md):
// the camera's frame ids unwrapped to 64 bits with gaps counted as lost frames (GVSP ids are 16 bit and
// skip 0), late frames taken back from the lost count, incomplete frames and unknown formats counted and
// dropped, the camera's stamp mapped to the host's monotonic clock through a ClockMapper (lower envelope of
// receive − stamp), the bounded queue that drops its oldest frame when full, and the waits that end on a
// frame, a lost camera or a disconnect. drivers/aravis feeds it from Aravis' stream; the in-process camera
// (simulators/in_process_camera.cc) from the simulated sensor, so both deliver frames the same way.

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string>

#include "drivers/camera.h"
#include "drivers/clock_mapper.h"

namespace scancell::drivers {

// Which moment of the exposure the camera's time stamp marks (a camera property: SFNC leaves it open).
enum class TimestampMark {
  exposure_start,
  exposure_end,
};

// One frame as the transport received it: a view of its pixels, valid during deliver().
struct ReceivedFrame {
  bool complete = true;                     // every packet came (false: counted incomplete, dropped)
  std::uint64_t raw_frame_id = 0;           // as the camera numbered it; 0 = no leader came (GVSP ids start at 1)
  std::optional<PixelFormat> pixel_format;  // nullopt: a format no driver reads
  int width = 0;
  int height = 0;
  int offset_x = 0;
  int offset_y = 0;
  double camera_time_s = 0.0;   // the camera's stamp of the frame
  double receive_time_s = 0.0;  // host monotonic time its first packet arrived
  double exposure_us = 0.0;     // the exposure in force
  const std::uint8_t* data = nullptr;
  std::size_t size_bytes = 0;
};

struct CameraFramePathOptions {
  int queue_frames = 8;
  ClockMapperOptions clock;
  TimestampMark timestamp_mark = TimestampMark::exposure_start;
};

class CameraFramePath {
 public:
  CameraFramePath(std::string camera_name, CameraFramePathOptions options);

  // The camera was opened (forgets a loss) or closed (wakes every waiter: not connected).
  void set_connected(bool connected);
  // The camera is gone: every wait ends with DeviceError(link_lost) naming `why` until set_connected(true).
  // The first reason is kept.
  void mark_lost(const std::string& why);
  bool connected() const;
  std::optional<std::string> lost_reason() const;

  // A stream starts: the queue is emptied and the id sequence starts again (the clock mapping is kept:
  // it is the camera's clock, not the stream's).
  void begin_stream();
  void drop_queued();

  // From the receive thread.
  void deliver(const ReceivedFrame& received);

  // The oldest queued frame, or nothing by the deadline; throws DeviceError(link_lost) when the camera was
  // lost and DeviceError(not_connected) when it was closed meanwhile.
  std::optional<Frame> wait(Deadline deadline);

  CameraStatistics statistics() const;
  // When the last frame (complete or not) arrived, or the stream began.
  HostClock::time_point last_frame_at() const;

 private:
  std::string camera_name_;
  CameraFramePathOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  bool connected_ = false;
  std::optional<std::string> lost_reason_;
  std::deque<Frame> queue_;
  CameraStatistics statistics_;
  std::uint64_t frame_index_ = 0;
  std::optional<std::uint64_t> last_raw_frame_id_;
  std::uint64_t unwrapped_frame_id_ = 0;
  ClockMapper clock_;
  HostClock::time_point last_frame_at_;
};

// Frame ids skipped between two GigE Vision block ids (16 bit, 0 skipped on wrap; extended 64-bit ids when
// either is above 0xFFFF).
std::uint64_t frames_skipped(std::uint64_t previous, std::uint64_t current);
// Whether `current` comes before `previous` (out of order or a repeat) rather than after a wrap.
bool is_late_frame(std::uint64_t previous, std::uint64_t current);

}  // namespace scancell::drivers
