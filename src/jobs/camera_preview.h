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
  std::string source = "idle";                  // "idle": a frame taken for this preview
  std::vector<std::string> warnings;            // the camera's, for a value it clamped or rounded
  double took_s = 0.0;                          // wall time of the whole preview
};

class CameraPreviewer {
 public:
  // The runner, the devices and the setup must outlive the previewer.
  CameraPreviewer(JobRunner& runner, CellDevices& devices, const CellSetup& setup);

  // Throws InvalidJob for a bad request, CameraBusy while a hardware job runs, CameraUnavailable when the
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
  std::mutex mutex_;  // one preview at a time (the extractor's scratch is reused)
  optics::StripeExtractor extractor_;
  std::vector<optics::StripePoint> stripe_;
};

}  // namespace scancell::jobs
