// The in-process camera: drivers::Camera with drivers/aravis' semantics, its frames rendered by the world at
// their mid-exposure time (the renderer the GigE Vision camera uses), stamped with the camera's tick clock.

#include <cmath>
#include <deque>
#include <random>
#include <thread>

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
  InProcessCamera(std::string name, std::shared_ptr<InProcessCell> cell, InProcessLink& link, InProcessCameraOptions options)
      : Camera(std::move(name)), cell_(std::move(cell)), link_(link), options_(options) {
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
    std::lock_guard lock(mutex_);
    generation_ = generation;
    connected_ = true;
    detail_ = "in-process camera " + cell_->world().scene().camera.serial + " (" + std::to_string(sensor_width_) + "x" +
              std::to_string(sensor_height_) + " Mono8)";
  }

  void disconnect() override {
    stop_stream(drivers::deadline_in(std::chrono::milliseconds(0)));
    std::lock_guard lock(mutex_);
    connected_ = false;
  }

  DeviceState state() const override {
    std::lock_guard lock(mutex_);
    if (!connected_) return DeviceState::disconnected;
    if (!link_.intact(generation_)) return DeviceState::fault;
    return streaming_ ? DeviceState::busy : DeviceState::ready;
  }

  std::string state_detail() const override {
    std::lock_guard lock(mutex_);
    if (connected_ && !link_.intact(generation_)) return "camera lost: the control channel does not answer";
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
    if (settings.width != 0 && applied.width != settings.width) changed("Width", std::to_string(settings.width), std::to_string(applied.width));
    if (settings.height != 0 && applied.height != settings.height) changed("Height", std::to_string(settings.height), std::to_string(applied.height));
    applied.offset_x = std::min(settings.offset_x, sensor_width_ - applied.width);
    applied.offset_y = std::min(settings.offset_y, sensor_height_ - applied.height);
    if (applied.offset_x != settings.offset_x) changed("OffsetX", std::to_string(settings.offset_x), std::to_string(applied.offset_x));
    if (applied.offset_y != settings.offset_y) changed("OffsetY", std::to_string(settings.offset_y), std::to_string(applied.offset_y));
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
    queue_.clear();
    if (applied_.trigger_mode == drivers::TriggerMode::free_run) {
      free_run_ = std::thread([this, generation] { free_run(generation); });
    }
  }

  void stop_stream(Deadline /*deadline*/) override {
    std::thread free_run;
    {
      std::lock_guard lock(mutex_);
      streaming_ = false;
      queue_.clear();
      free_run.swap(free_run_);
    }
    changed_.notify_all();
    if (free_run.joinable()) free_run.join();
  }

  bool streaming() const override {
    std::lock_guard lock(mutex_);
    return streaming_;
  }

  std::optional<drivers::Frame> wait_frame(Deadline deadline) override {
    std::unique_lock lock(mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, "not connected");
    for (;;) {
      if (!queue_.empty()) {
        drivers::Frame frame = std::move(queue_.front());
        queue_.pop_front();
        return frame;
      }
      if (streaming_ && !link_.intact(stream_generation_)) {
        throw DeviceError(name(), DeviceErrorKind::link_lost, "camera lost while streaming (no frame, the control channel does not answer)");
      }
      if (HostClock::now() >= deadline) return std::nullopt;
      // Short slices: a lost link is noticed within one.
      changed_.wait_until(lock, std::min(deadline, HostClock::now() + std::chrono::milliseconds(5)));
    }
  }

  drivers::Frame trigger_frame(Deadline deadline) override {
    const std::uint64_t generation = usable("TriggerSoftware");
    {
      std::lock_guard lock(mutex_);
      if (!streaming_ || applied_.trigger_mode != drivers::TriggerMode::software) {
        throw DeviceError(name(), DeviceErrorKind::refused, "trigger_frame() needs the stream started in software-trigger mode");
      }
      queue_.clear();
    }
    link_.request(generation, "TriggerSoftware", deadline);
    // The exposure starts at the trigger; the frame is rendered once it has ended, at its middle.
    const double start_s = cell_->clock().now_s();
    if (std::optional<drivers::Frame> frame = expose(start_s, generation)) return std::move(*frame);
    // The frame came incomplete (lost packets) and was dropped, as the Aravis driver drops it: nothing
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

  drivers::CameraStatistics statistics() const override {
    std::lock_guard lock(mutex_);
    return statistics_;
  }

 private:
  std::uint64_t usable(const char* what) const {
    std::lock_guard lock(mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, std::string(what) + ": not connected");
    if (!link_.intact(generation_)) {
      throw DeviceError(name(), DeviceErrorKind::link_lost, std::string(what) + ": camera lost (the control channel does not answer)");
    }
    return generation_;
  }

  // Exposes one frame from world time start_s (waits until the exposure has ended), renders it and counts
  // it. Nothing when it came incomplete or the link broke meanwhile.
  std::optional<drivers::Frame> expose(double start_s, std::uint64_t generation) {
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
    if (!link_.sleep_until(generation, cell_->clock().wall_at(start_s + exposure_s))) return std::nullopt;
    drivers::Frame frame;
    frame.width = settings.width;
    frame.height = settings.height;
    frame.pixel_format = drivers::PixelFormat::mono8;
    frame.exposure_us = settings.exposure_us;
    frame.pixels.assign(static_cast<std::size_t>(frame.width) * frame.height, 0);
    const double mid_s = start_s + 0.5 * exposure_s;
    cell_->world().render(mid_s, exposure,
                          ImageView{frame.pixels.data(), frame.width, frame.height, settings.offset_x, settings.offset_y});
    const CameraConfig& camera = cell_->world().scene().camera;
    // Stamped like a camera without PTP: its own tick clock at the start of the exposure.
    frame.camera_time_s = camera.clock_offset_s + (1.0 + camera.clock_drift_ppm * 1e-6) * start_s;
    frame.mid_exposure_time_s = cell_->host_time_s(mid_s);
    std::lock_guard lock(mutex_);
    frame.camera_frame_id = ++camera_frame_id_;
    if (lost_packets(frame.pixels.size(), settings.packet_size_bytes)) {
      ++statistics_.frames_incomplete;
      return std::nullopt;
    }
    frame.frame_index = next_frame_index_++;
    ++statistics_.frames_delivered;
    return frame;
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
      std::optional<drivers::Frame> frame = expose(start_s, generation);
      {
        std::lock_guard lock(mutex_);
        if (!streaming_) return;
        if (frame) {
          if (queue_.size() >= static_cast<std::size_t>(options_.queue_frames)) {
            queue_.pop_front();
            ++statistics_.frames_dropped;
          }
          queue_.push_back(std::move(*frame));
        }
      }
      changed_.notify_all();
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

  mutable std::mutex mutex_;
  std::condition_variable changed_;
  bool connected_ = false;
  std::uint64_t generation_ = 0;
  std::uint64_t stream_generation_ = 0;
  std::string detail_;
  CameraSettings applied_;
  bool laser_on_ = true;  // the simulated camera's power-on outputs
  bool light_on_ = false;
  bool streaming_ = false;
  std::deque<drivers::Frame> queue_;
  drivers::CameraStatistics statistics_;
  std::uint64_t camera_frame_id_ = 0;
  std::uint64_t next_frame_index_ = 0;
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
