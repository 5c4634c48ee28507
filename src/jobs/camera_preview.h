#pragma once
// The live camera view of the console (issue 18): what an operator looks at to set up a new part. One
// frame at a time, taken with a software trigger and the laser on, its stripe extracted as a scan would
// extract it, drawn on a small PNG (report::render_stripe_preview). It uses the camera only while the
// hardware lane is free (JobRunner::run_while_hardware_idle): a preview never touches the camera while a
// hardware job runs, and no job starts while a preview takes its frame (a few tens of ms).
//
// Exposure and gain may be given for one preview; the camera clamps or rounds them to its own ranges and
// increments (configure()'s read-back), and the preview reports what was applied. The cell's setup (what
// the jobs configure) is not changed: every job configures the camera itself.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "jobs/cell_operations.h"

namespace scancell::jobs {

// The camera is in use by a hardware job (or by another preview): nothing was done.
class CameraBusy : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The camera is not connected or failed while the preview took its frame (the device's own message).
class CameraUnavailable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The latest frame a running scan saw, for the live view while the camera is the scan's: offer() is called
// with every frame on the scan's thread and copies one at most every `min_interval` (an atomic time check
// otherwise, no copy), recent() hands out a copy of the last one kept if it is young enough.
class LatestFrame {
 public:
  explicit LatestFrame(std::chrono::milliseconds min_interval = std::chrono::milliseconds(250))
      : min_interval_ns_(std::chrono::duration_cast<std::chrono::nanoseconds>(min_interval).count()) {}
  void offer(const drivers::Frame& frame);
  std::optional<drivers::Frame> recent(std::chrono::milliseconds max_age) const;
  std::uint64_t copies() const { return copies_.load(); }

 private:
  const std::int64_t min_interval_ns_;
  std::atomic<std::int64_t> next_copy_ns_{0};
  std::atomic<std::uint64_t> copies_{0};
  mutable std::mutex mutex_;
  std::optional<drivers::Frame> frame_;
  std::chrono::steady_clock::time_point kept_at_{};
};

struct CameraPreviewRequest {
  std::optional<double> exposure_us;  // > 0; the camera clamps it to its range
  std::optional<double> gain;         // >= 0, the camera's Gain units (dB on SFNC cameras)
  // The picture's largest size: the frame is scaled down to fit (never up).
  int max_width_px = 640;
  int max_height_px = 480;
};

struct CameraPreview {
  std::vector<std::uint8_t> png;
  int width_px = 0, height_px = 0;              // of the picture
  int frame_width_px = 0, frame_height_px = 0;  // of the camera frame
  int stripe_points = 0;                        // valid stripe points found
  int stripe_lines = 0;                         // lines the extractor looked at
  double exposure_us = 0.0, gain = 0.0;         // as the camera applied them (read back)
  // "idle": a frame taken for this preview; "scan": the latest frame of the running scan (job_id), as the
  // scan's settings took it (nothing changed).
  std::string source = "idle";
  std::int64_t job_id = 0;
  std::vector<std::string> warnings;  // the camera's, for a value it clamped or rounded
  double took_s = 0.0;                // wall time of the whole preview
};

class CameraPreviewer {
 public:
  // The runner, the devices and the setup must outlive the previewer.
  // `latest`, when given, is what the scan fills (CellContext::latest_frame).
  CameraPreviewer(JobRunner& runner, CellDevices& devices, const CellSetup& setup, const LatestFrame* latest = nullptr);

  // While a hardware job runs: its latest frame when it offered one in the last second (a scan), else
  // CameraBusy. Throws InvalidJob for a bad request, CameraBusy while a hardware job runs without a frame
  // (or when exposure or gain are asked for while one runs), CameraUnavailable when the
  // camera is not ready or fails (the laser is switched off and the stream stopped in any case).
  CameraPreview take(const CameraPreviewRequest& request);

  // Limits on a request (the API documents them).
  static constexpr double kMaxExposureUs = 1e6;
  static constexpr double kMaxGain = 100.0;
  static constexpr int kMaxPictureSidePx = 1280;

 private:
  JobRunner& runner_;
  CellDevices& devices_;
  const CellSetup& setup_;
  const LatestFrame* latest_;
  std::mutex mutex_;  // one preview at a time (the extractor's scratch is reused)
  optics::StripeExtractor extractor_;
  std::vector<optics::StripePoint> stripe_;

  // Extracts the stripe of `frame` and renders it into `preview`.
  void render(const drivers::Frame& frame, const CameraPreviewRequest& request, CameraPreview& preview);
};

}  // namespace scancell::jobs
