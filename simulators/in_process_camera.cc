// The in-process camera: the simulated camera's face (its feature ranges, its tick clock, its 16-bit frame
// ids, its packet loss) over the frame path the Aravis driver uses (drivers/camera_frame_path.h): each frame
// is rendered by the world at its mid-exposure time (the renderer the GigE Vision camera uses), handed over
// as received — stamp, id, receive time, complete or not — and unwrapped, counted, clock-mapped and queued
// by the same code as a frame off the wire.

#include <cmath>
#include <random>
#include <thread>

#include "drivers/camera_frame_path.h"
#include "simulators/in_process_link.h"

namespace scancell::simulators {
namespace {

using drivers::CameraOutput;
using drivers::CameraSettings;
using drivers::Deadline;
using drivers::DeviceError;
using drivers::DeviceErrorKind;
using drivers::DeviceState;
using drivers::HostClock;

// The ranges of simulators/scancell-sim-camera.xml, so configure() rounds and clamps as the camera does.
constexpr double kMinExposureUs = 10.0;
constexpr double kMaxExposureUs = 1000000.0;
constexpr double kMaxGainDb = 24.0;
// GVSP: IP + UDP + GVSP header per packet, and the leader and trailer of each frame.
constexpr int kPacketOverheadBytes = 36;
constexpr int kLeaderAndTrailerPackets = 2;

class InProcessCamera final : public drivers::Camera {
 public:
  InProcessCamera(std::string name, std::shared_ptr<InProcessCell> cell, InProcessLink& link,
                  InProcessCameraOptions options)
      : Camera(std::move(name)),
        cell_(std::move(cell)),
        link_(link),
        options_(options),
        frames_(this->name(), frame_path_options(*cell_, options)) {
    const auto& size = cell_->world().camera_model().image_size();
    sensor_width_ = size.width_px;
    sensor_height_ = size.height_px;
    applied_.width = sensor_width_;
    applied_.height = sensor_height_;
    applied_.frame_rate_hz = options_.default_frame_rate_hz;
    applied_.packet_size_bytes = options_.packet_size_bytes;
  }

  ~InProcessCamera() override { stop_stream(drivers::deadline_in(std::chrono::milliseconds(0))); }

  void connect(Deadline deadline) override {
    const std::uint64_t generation = link_.open(deadline, "connect");
    // A camera opened again (after it was lost) does not stream until asked, as drivers/aravis, which
    // applies the configuration again: the settings and outputs held here are that configuration.
    stop_stream(deadline);
    frames_.set_connected(true);
    std::lock_guard lock(mutex_);
    generation_ = generation;
    detail_ = "in-process camera " + cell_->world().scene().camera.serial + " (" + std::to_string(sensor_width_) + "x" +
              std::to_string(sensor_height_) + " Mono8)";
  }

  void disconnect() override {
    stop_stream(drivers::deadline_in(std::chrono::milliseconds(0)));
    frames_.set_connected(false);
  }

  DeviceState state() const override {
    if (!frames_.connected()) return DeviceState::disconnected;
    std::lock_guard lock(mutex_);
    if (!link_.intact(generation_)) return DeviceState::fault;
    return streaming_ ? DeviceState::busy : DeviceState::ready;
  }

  std::string state_detail() const override {
    const bool connected = frames_.connected();
    std::lock_guard lock(mutex_);
    if (connected && !link_.intact(generation_)) return "camera lost: the control channel does not answer";
    return detail_;
  }

  drivers::CameraConfigureReport configure(const CameraSettings& settings, Deadline deadline) override {
    settings.Check();
    const std::uint64_t generation = usable("configure");
    {
      std::lock_guard lock(mutex_);
      if (streaming_) throw DeviceError(name(), DeviceErrorKind::refused, "configure() while streaming");
    }
    link_.request(generation, "configure", deadline);
    drivers::CameraConfigureReport report;
    CameraSettings applied = settings;
    auto changed = [&](const std::string& what, const std::string& asked, const std::string& got) {
      report.warnings.push_back(what + ": asked " + asked + ", the camera set " + got);
    };
    applied.width = settings.width == 0 ? sensor_width_ : std::min(settings.width, sensor_width_);
    applied.height = settings.height == 0 ? sensor_height_ : std::min(settings.height, sensor_height_);
    if (settings.width != 0 && applied.width != settings.width)
      changed("Width", std::to_string(settings.width), std::to_string(applied.width));
    if (settings.height != 0 && applied.height != settings.height)
      changed("Height", std::to_string(settings.height), std::to_string(applied.height));
    applied.offset_x = std::min(settings.offset_x, sensor_width_ - applied.width);
    applied.offset_y = std::min(settings.offset_y, sensor_height_ - applied.height);
    if (applied.offset_x != settings.offset_x)
      changed("OffsetX", std::to_string(settings.offset_x), std::to_string(applied.offset_x));
    if (applied.offset_y != settings.offset_y)
      changed("OffsetY", std::to_string(settings.offset_y), std::to_string(applied.offset_y));
    if (settings.pixel_format != drivers::PixelFormat::mono8) {
      applied.pixel_format = drivers::PixelFormat::mono8;
      changed("PixelFormat", drivers::pixel_format_name(settings.pixel_format), "Mono8 (the only format)");
    }
    applied.exposure_us = std::clamp(std::round(settings.exposure_us), kMinExposureUs, kMaxExposureUs);
    if (applied.exposure_us != settings.exposure_us) {
      changed("ExposureTime", std::to_string(settings.exposure_us), std::to_string(applied.exposure_us));
    }
    applied.gain = std::min(std::round(settings.gain * 100.0) / 100.0, kMaxGainDb);
    if (applied.gain != settings.gain) changed("Gain", std::to_string(settings.gain), std::to_string(applied.gain));
    if (settings.frame_rate_hz == 0.0) applied.frame_rate_hz = options_.default_frame_rate_hz;
    if (settings.packet_size_bytes == 0) applied.packet_size_bytes = options_.packet_size_bytes;
    std::lock_guard lock(mutex_);
    applied_ = applied;
    report.applied = applied;
    return report;
  }

  CameraSettings settings() const override {
    std::lock_guard lock(mutex_);
    return applied_;
  }

  void start_stream(Deadline deadline) override {
    const std::uint64_t generation = usable("AcquisitionStart");
    link_.request(generation, "AcquisitionStart", deadline);
    std::lock_guard lock(mutex_);
    if (streaming_) return;
    streaming_ = true;
    stream_generation_ = generation;
    frames_.begin_stream();
    if (applied_.trigger_mode == drivers::TriggerMode::free_run) {
      free_run_ = std::thread([this, generation] { free_run(generation); });
    }
  }

  void stop_stream(Deadline /*deadline*/) override {
    std::thread free_run;
    {
      std::lock_guard lock(mutex_);
      streaming_ = false;
      free_run.swap(free_run_);
    }
    changed_.notify_all();
    if (free_run.joinable()) free_run.join();
    frames_.drop_queued();
  }

  bool streaming() const override {
    std::lock_guard lock(mutex_);
    return streaming_;
  }

  std::optional<drivers::Frame> wait_frame(Deadline deadline) override {
    // In short slices: between them, a broken link while streaming is the camera lost, as the Aravis
    // driver learns it from its control channel.
    for (;;) {
      const Deadline slice = std::min(deadline, HostClock::now() + std::chrono::milliseconds(5));
      if (std::optional<drivers::Frame> frame = frames_.wait(slice)) return frame;
      {
        std::lock_guard lock(mutex_);
        if (streaming_ && !link_.intact(stream_generation_)) {
          frames_.mark_lost("no frame, the control channel does not answer");
        }
      }
      if (HostClock::now() >= deadline) return frames_.wait(deadline);
    }
  }

  drivers::Frame trigger_frame(Deadline deadline) override {
    const std::uint64_t generation = usable("TriggerSoftware");
    {
      std::lock_guard lock(mutex_);
      if (!streaming_ || applied_.trigger_mode != drivers::TriggerMode::software) {
        throw DeviceError(name(), DeviceErrorKind::refused,
                          "trigger_frame() needs the stream started in software-trigger mode");
      }
    }
    frames_.drop_queued();
    link_.request(generation, "TriggerSoftware", deadline);
    // The exposure starts at the trigger; the frame is rendered once it has ended, at its middle.
    expose(cell_->clock().now_s(), generation);
    if (std::optional<drivers::Frame> frame = frames_.wait(drivers::deadline_in(std::chrono::milliseconds(0)))) {
      return std::move(*frame);
    }
    // The frame came incomplete (lost packets) and was dropped by the frame path, as off the wire: nothing
    // comes for this trigger.
    if (!link_.sleep_until(generation, deadline)) {
      throw DeviceError(name(), DeviceErrorKind::link_lost, "camera lost while waiting for the triggered frame");
    }
    throw DeviceError(name(), DeviceErrorKind::timeout, "no frame came for the software trigger before the deadline");
  }

  void set_output(CameraOutput output, bool on, Deadline deadline) override {
    link_.request(usable(output == CameraOutput::laser ? "laser output" : "light output"), "UserOutputValue", deadline);
    std::lock_guard lock(mutex_);
    (output == CameraOutput::laser ? laser_on_ : light_on_) = on;
  }

  drivers::CameraStatistics statistics() const override { return frames_.statistics(); }

 private:
  std::uint64_t usable(const char* what) const {
    if (!frames_.connected())
      throw DeviceError(name(), DeviceErrorKind::not_connected, std::string(what) + ": not connected");
    if (!link_.intact(generation_)) {
      throw DeviceError(name(), DeviceErrorKind::link_lost,
                        std::string(what) + ": camera lost (the control channel does not answer)");
    }
    std::lock_guard lock(mutex_);
    return generation_;
  }

  // The frame path's options: the driver's queue, and a clock mapper that accepts the simulated camera's
  // drift against the host (its ticks run on the world clock: 1/time_scale − 1, −75 % at a time scale of 4,
  // as clock_max_drift_ppm does for scancell-sim in config/simulated-cell.json) and starts from it: the
  // in-process camera knows its cell's time scale, which the socket path learns in min_drift_span_s.
  static drivers::CameraFramePathOptions frame_path_options(InProcessCell& cell,
                                                            const InProcessCameraOptions& options) {
    drivers::CameraFramePathOptions path;
    path.queue_frames = options.queue_frames;
    path.timestamp_mark = drivers::TimestampMark::exposure_start;
    const double camera_rate = (1.0 + cell.world().scene().camera.clock_drift_ppm * 1e-6) * cell.clock().time_scale();
    const double drift_ppm = std::abs(1.0 / camera_rate - 1.0) * 1e6;
    path.clock.max_drift_ppm = std::clamp(drift_ppm * 1.05 + 1000.0, path.clock.max_drift_ppm, 999999.0);
    path.clock.nominal_drift = 1.0 / camera_rate - 1.0;
    return path;
  }

  // Exposes one frame from world time start_s (waits until the exposure has ended), renders it and hands it
  // to the frame path as the transport would: the camera's stamp (its tick clock at the start of the
  // exposure, like a camera without PTP), its 16-bit GVSP block id, the host time it arrived (the end of
  // the exposure: the in-process transfer takes no time) and whether every packet came.
  void expose(double start_s, std::uint64_t generation) {
    CameraSettings settings;
    FrameExposure exposure;
    {
      std::lock_guard lock(mutex_);
      settings = applied_;
      exposure.laser_on = laser_on_;
      exposure.light_on = light_on_;
    }
    exposure.exposure_us = settings.exposure_us;
    exposure.gain_db = settings.gain;
    const double exposure_s = settings.exposure_us * 1e-6;
    if (!link_.sleep_until(generation, cell_->clock().wall_at(start_s + exposure_s))) return;
    pixels_.assign(static_cast<std::size_t>(settings.width) * settings.height, 0);
    cell_->world().render(
        start_s + 0.5 * exposure_s, exposure,
        ImageView{pixels_.data(), settings.width, settings.height, settings.offset_x, settings.offset_y});
    const CameraConfig& camera = cell_->world().scene().camera;
    drivers::ReceivedFrame received;
    received.camera_time_s = camera.clock_offset_s + (1.0 + camera.clock_drift_ppm * 1e-6) * start_s;
    received.receive_time_s = cell_->host_time_s(start_s + exposure_s);
    received.exposure_us = settings.exposure_us;
    received.pixel_format = drivers::PixelFormat::mono8;
    received.width = settings.width;
    received.height = settings.height;
    received.offset_x = settings.offset_x;
    received.offset_y = settings.offset_y;
    received.data = pixels_.data();
    received.size_bytes = pixels_.size();
    {
      std::lock_guard lock(mutex_);
      // GigE Vision 1.x block ids: 16 bit, 1 … 65535, skipping 0 on wrap.
      camera_frame_id_ = camera_frame_id_ % 0xFFFF + 1;
      received.raw_frame_id = camera_frame_id_;
      received.complete = !lost_packets(pixels_.size(), settings.packet_size_bytes);
    }
    frames_.deliver(received);
  }

  // The packet-loss fault: whether any packet of a frame of `bytes` was lost (caller holds mutex_).
  bool lost_packets(std::size_t bytes, int packet_size_bytes) {
    std::uint64_t seed = 0;
    const double ratio = link_.packet_loss(seed);
    if (ratio <= 0.0) return false;
    if (seed != loss_seed_) {
      loss_seed_ = seed;
      loss_random_.seed(seed);
    }
    const std::size_t payload = static_cast<std::size_t>(packet_size_bytes - kPacketOverheadBytes);
    const double packets = std::ceil(static_cast<double>(bytes) / payload) + kLeaderAndTrailerPackets;
    const double intact = std::pow(1.0 - ratio, packets);
    return std::uniform_real_distribution<double>(0.0, 1.0)(loss_random_) >= intact;
  }

  // Free run: one frame per period of world time; a period shorter than the host can render stretches to
  // the render time (frames are never lost for it, only late).
  void free_run(std::uint64_t generation) {
    double start_s = cell_->clock().now_s();
    for (;;) {
      double period_s = 0.0;
      {
        std::lock_guard lock(mutex_);
        if (!streaming_) return;
        period_s = 1.0 / applied_.frame_rate_hz;
      }
      expose(start_s, generation);
      if (!link_.intact(generation)) return;  // the camera is gone: wait_frame() reports it
      start_s = std::max(start_s + period_s, cell_->clock().now_s());
      std::unique_lock lock(mutex_);
      changed_.wait_until(lock, cell_->clock().wall_at(start_s), [&] { return !streaming_; });
    }
  }

  std::shared_ptr<InProcessCell> cell_;
  InProcessLink& link_;
  InProcessCameraOptions options_;
  int sensor_width_ = 0;
  int sensor_height_ = 0;

  drivers::CameraFramePath frames_;
  std::vector<std::uint8_t> pixels_;  // the sensor's image of the frame being exposed (one exposer at a time)

  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::uint64_t generation_ = 0;
  std::uint64_t stream_generation_ = 0;
  std::string detail_;
  CameraSettings applied_;
  bool laser_on_ = true;  // the simulated camera's power-on outputs
  bool light_on_ = false;
  bool streaming_ = false;
  std::uint64_t camera_frame_id_ = 0;
  std::uint64_t loss_seed_ = 0;
  std::mt19937_64 loss_random_;
  std::thread free_run_;
};

}  // namespace

std::unique_ptr<drivers::Camera> make_in_process_camera(const std::string& name, std::shared_ptr<InProcessCell> cell,
                                                        InProcessLink& link, const InProcessCameraOptions& options) {
  return std::make_unique<InProcessCamera>(name, std::move(cell), link, options);
}

}  // namespace scancell::simulators
