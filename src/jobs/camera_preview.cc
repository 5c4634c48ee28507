#include "jobs/camera_preview.h"

#include <chrono>
#include <cmath>

#include "drivers/device_error.h"
#include "report/stripe_overlay_picture.h"

namespace scancell::jobs {

CameraPreviewer::CameraPreviewer(JobRunner& runner, CellDevices& devices, const CellSetup& setup)
    : runner_(runner), devices_(devices), setup_(setup), extractor_(setup.stripe) {}

CameraPreview CameraPreviewer::take(const CameraPreviewRequest& request) {
  if (request.exposure_us &&
      !(std::isfinite(*request.exposure_us) && *request.exposure_us > 0.0 && *request.exposure_us <= kMaxExposureUs)) {
    throw InvalidJob("exposure_us: must be > 0 and at most " + std::to_string(static_cast<int>(kMaxExposureUs)));
  }
  if (request.gain && !(std::isfinite(*request.gain) && *request.gain >= 0.0 && *request.gain <= kMaxGain)) {
    throw InvalidJob("gain: must be between 0 and " + std::to_string(static_cast<int>(kMaxGain)));
  }
  if (request.max_width_px < 16 || request.max_width_px > kMaxPictureSidePx || request.max_height_px < 16 ||
      request.max_height_px > kMaxPictureSidePx) {
    throw InvalidJob("max_width_px, max_height_px: must be 16.." + std::to_string(kMaxPictureSidePx));
  }
  drivers::CameraSettings settings = setup_.camera;
  settings.trigger_mode = drivers::TriggerMode::software;
  if (request.exposure_us) settings.exposure_us = *request.exposure_us;
  if (request.gain) settings.gain = *request.gain;

  const auto started = std::chrono::steady_clock::now();
  std::unique_lock lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock()) throw CameraBusy("busy: another camera preview is being taken");
  CameraPreview preview;
  bool ran = false;
  try {
    ran = runner_.run_while_hardware_idle([&] {
      devices_.require_ready({"camera"});
      drivers::Camera& camera = *devices_.camera;
      drivers::CameraConfigureReport configured;
      drivers::Frame frame;
      {
        // The stream stopped and the laser off on the way out, whatever happened (best effort).
        struct Off {
          drivers::Camera& camera;
          ~Off() {
            try {
              if (camera.streaming()) camera.stop_stream(drivers::deadline_in(kDeviceRequest));
              camera.set_output(drivers::CameraOutput::laser, false, drivers::deadline_in(kDeviceRequest));
            } catch (...) {
              // The camera's own fault is what the preview reports.
            }
          }
        } off{camera};
        configured = camera.configure(settings, drivers::deadline_in(kDeviceRequest));
        camera.set_output(drivers::CameraOutput::light, false, drivers::deadline_in(kDeviceRequest));
        camera.set_output(drivers::CameraOutput::laser, true, drivers::deadline_in(kDeviceRequest));
        camera.start_stream(drivers::deadline_in(kDeviceRequest));
        frame = trigger_frame_retrying(camera);
      }
      // The frame's own pixels (not sensor pixels): they are what the picture draws.
      extractor_.extract(image_view(frame), stripe_);
      report::StripeOverlayData data;
      data.image = image_view(frame);
      data.stripe = stripe_;
      data.scan = setup_.stripe.scan;
      const report::Picture picture = report::render_stripe_preview(data, request.max_width_px, request.max_height_px);
      preview.png = picture.png;
      preview.width_px = picture.width_px;
      preview.height_px = picture.height_px;
      preview.frame_width_px = frame.width;
      preview.frame_height_px = frame.height;
      preview.stripe_lines = static_cast<int>(stripe_.size());
      for (const optics::StripePoint& point : stripe_) preview.stripe_points += point.valid ? 1 : 0;
      preview.exposure_us = configured.applied.exposure_us;
      preview.gain = configured.applied.gain;
      preview.warnings = configured.warnings;
    });
  } catch (const drivers::DeviceError& error) {
    throw CameraUnavailable(error.what());  // it names the device
  }
  if (!ran) {
    const auto job = runner_.running_hardware_job();
    throw CameraBusy(job ? "busy: job " + std::to_string(*job) + " is using the hardware; no preview until it ends"
                         : "busy: the hardware is in use; try again");
  }
  preview.took_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return preview;
}

}  // namespace scancell::jobs
