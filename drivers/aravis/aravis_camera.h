#pragma once
// A GigE Vision camera through Aravis 0.8 (gige-camera.md). Aravis and GLib stay in the .cc (pimpl).
//
// Opens by address ("192.168.1.20") or by Aravis id ("Vendor-Model-Serial"), checks it holds the control
// channel (arv_gv_device_is_controller: a client that comes back inside the 3 s heartbeat window may not),
// sets every feature of CameraSettings and reads each back, streams into a bounded pool of Aravis buffers
// with the socket buffer on AUTO, copies each complete frame into a bounded queue, counts incomplete and
// lost frames (frame ids unwrapped from 16 bits), and stamps every frame at mid-exposure on the host's
// monotonic clock through a ClockMapper (camera time stamp vs the host time its first packet came).
// A lost camera (Aravis' control-lost, which fires seconds late, or a failed probe of the control channel
// after `frame_timeout_ms` without a frame) turns every call into DeviceError(link_lost); connect() opens it
// again and applies the whole configuration (settings and outputs) again.

#include <memory>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

#include "drivers/camera.h"
#include "drivers/camera_frame_path.h"
#include "drivers/clock_mapper.h"

namespace scancell::drivers::aravis {

// A camera output that switches the laser or the light: optionally select it (e.g. LineSelector = Line1 or
// UserOutputSelector = UserOutput0), then write the value feature (LineSource, UserOutputValue, …) with the
// on or off value, whose JSON type picks the feature type (bool, integer or enumeration string).
struct OutputSwitch {
  std::string selector_feature;  // empty: no selector
  std::string selector_value;
  std::string value_feature;  // empty: this output is not configured
  nlohmann::json on_value = true;
  nlohmann::json off_value = false;
  bool configured() const { return !value_feature.empty(); }
};

using drivers::TimestampMark;  // exposure_start: most SFNC cameras latch their stamp when the exposure starts

struct AravisCameraOptions {
  std::string camera;           // address or Aravis device id (required)
  int buffer_count = 16;        // Aravis buffers in the stream's pool
  int queue_frames = 8;         // complete frames waiting for wait_frame(); the oldest is dropped past this
  int socket_buffer_bytes = 0;  // 0: ARV_GV_STREAM_SOCKET_BUFFER_AUTO; else fixed (capped by net.core.rmem_max)
  // Let Aravis receive through its AF_PACKET ring when the process has CAP_NET_RAW (the systemd unit grants
  // none); off: the plain UDP socket, whose kernel drops are counted (packets_dropped_by_receive_buffer).
  bool packet_socket = false;
  // The nice level of Aravis' receiver thread (−20 … 19; 0 leaves it at the process's). Lowering it needs
  // CAP_SYS_NICE or the systemd unit's LimitNICE; where refused it stays as it was (statistics() tells).
  int receive_thread_nice = -10;
  // No frame for this long while free-running (at least three frame periods): the camera is lost; while
  // triggered or never configured: the control channel is asked once per timeout.
  int frame_timeout_ms = 1000;
  TimestampMark timestamp_mark = TimestampMark::exposure_start;
  OutputSwitch laser;
  OutputSwitch light;
  std::optional<CameraSettings> settings;  // applied at every connect when given
  ClockMapperOptions clock;

  void Check() const;
  // The keys of devices.camera when driver = "aravis" (config/README.md); unknown keys are refused.
  static AravisCameraOptions from_json(const nlohmann::json& settings);
};

class AravisCamera final : public Camera {
 public:
  AravisCamera(std::string name, AravisCameraOptions options);
  ~AravisCamera() override;

  void connect(Deadline deadline) override;
  void disconnect() override;
  DeviceState state() const override;
  std::string state_detail() const override;

  CameraConfigureReport configure(const CameraSettings& settings, Deadline deadline) override;
  CameraSettings settings() const override;
  void start_stream(Deadline deadline) override;
  void stop_stream(Deadline deadline) override;
  bool streaming() const override;
  std::optional<Frame> wait_frame(Deadline deadline) override;
  Frame trigger_frame(Deadline deadline) override;
  void set_output(CameraOutput output, bool on, Deadline deadline) override;
  CameraStatistics statistics() const override;

  // Reads an integer feature (for tests and diagnostics); throws DeviceError.
  long long integer_feature(const std::string& feature);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

// Frame-id bookkeeping (GVSP block ids are 16 bit and skip 0 on wrap): the shared frame path's.
using drivers::frames_skipped;
using drivers::is_late_frame;

}  // namespace scancell::drivers::aravis
