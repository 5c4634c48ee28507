#include "simulators/gige_camera.h"

#include <arv.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <stdexcept>

namespace scancell::simulators {

namespace {

constexpr std::uint32_t kMinWallFramePeriodUs = 1000;  // the fake camera's own minimum

void fill_callback(ArvBuffer* buffer, void* camera, guint32 /*exposure_time_us*/, guint32 /*gain*/,
                   ArvPixelFormat /*pixel_format*/) {
  static_cast<SimulatedGigeCamera*>(camera)->fill(buffer);
}

std::uint32_t read(ArvFakeCamera* camera, std::uint32_t address) {
  guint32 value = 0;
  arv_fake_camera_read_register(camera, address, &value);
  return value;
}

void write(ArvFakeCamera* camera, std::uint32_t address, std::uint32_t value) {
  arv_fake_camera_write_register(camera, address, value);
}

}  // namespace

void GigeCameraOptions::Check() const {
  if (interface.empty()) throw std::invalid_argument("camera: interface is empty");
  if (serial.empty() || serial.size() > 15) throw std::invalid_argument("camera: serial must be 1..15 characters");
  if (!(trigger_frequency_hz >= 1.0 && trigger_frequency_hz <= 10000.0)) {
    throw std::invalid_argument("camera: trigger_frequency_hz must be in 1..10000");
  }
  if (!(frame_rate_hz > 0.0 && frame_rate_hz <= 1000.0))
    throw std::invalid_argument("camera: frame_rate_hz must be in (0, 1000]");
}

SimulatedGigeCamera::SimulatedGigeCamera(World& world, const GigeCameraOptions& options)
    : world_(world), options_(options), device_id_("Aravis-Fake-" + options.serial) {
  options_.Check();
  // Aravis reads the description from a file.
  char name[] = "/tmp/scancell-sim-camera-XXXXXX.xml";
  const int fd = mkstemps(name, 4);
  if (fd < 0) throw std::runtime_error("camera: cannot create a temporary GenICam file");
  ::close(fd);
  xml_path_ = name;
  std::ofstream(xml_path_) << kSimulatedCameraGenicamXml;
  create();
}

SimulatedGigeCamera::~SimulatedGigeCamera() {
  std::lock_guard lock(mutex_);
  destroy();
  std::error_code ignored;
  std::filesystem::remove(xml_path_, ignored);
}

void SimulatedGigeCamera::create() {
  ArvGvFakeCamera* gv_camera =
      arv_gv_fake_camera_new_full(options_.interface.c_str(), options_.serial.c_str(), xml_path_.c_str());
  if (gv_camera == nullptr || !arv_gv_fake_camera_is_running(gv_camera)) {
    if (gv_camera != nullptr) g_object_unref(gv_camera);
    throw std::runtime_error("camera: cannot start a GigE Vision camera on '" + options_.interface +
                             "' (is port 3956 taken by another camera on this address?)");
  }
  ArvFakeCamera* camera = arv_gv_fake_camera_get_fake_camera(gv_camera);
  arv_fake_camera_set_trigger_frequency(camera, options_.trigger_frequency_hz);
  const auto& size = world_.camera_model().image_size();
  write(camera, ARV_FAKE_CAMERA_REGISTER_SENSOR_WIDTH, size.width_px);
  write(camera, ARV_FAKE_CAMERA_REGISTER_SENSOR_HEIGHT, size.height_px);
  write(camera, ARV_FAKE_CAMERA_REGISTER_WIDTH, size.width_px);
  write(camera, ARV_FAKE_CAMERA_REGISTER_HEIGHT, size.height_px);
  write(camera, ARV_FAKE_CAMERA_REGISTER_X_OFFSET, 0);
  write(camera, ARV_FAKE_CAMERA_REGISTER_Y_OFFSET, 0);
  write(camera, ARV_FAKE_CAMERA_REGISTER_PIXEL_FORMAT, ARV_PIXEL_FORMAT_MONO_8);
  write(camera, ARV_FAKE_CAMERA_REGISTER_EXPOSURE_TIME_US, 1000);
  write(camera, kCameraGainCentiDbRegister, 0);
  write(camera, kCameraFramePeriodWorldUsRegister,
        static_cast<std::uint32_t>(std::lround(1e6 / options_.frame_rate_hz)));
  write(camera, kCameraUserOutputRegister + 0, 1);  // laser on at power-on
  write(camera, kCameraUserOutputRegister + 4, 0);  // light off
  follow_frame_period(camera);
  arv_fake_camera_set_fill_pattern(camera, fill_callback, this);
  // The fake camera's thread reads the ratio per packet without a lock; a double store is atomic on the
  // platforms Aravis runs on, and a packet sent under the old ratio is of no consequence.
  g_object_set(gv_camera, "gvsp-lost-ratio", packet_loss_ratio_, nullptr);
  gv_camera_ = gv_camera;
  fake_camera_ = camera;
}

void SimulatedGigeCamera::destroy() {
  if (gv_camera_ == nullptr) return;
  // Unref stops the camera's threads (and waits for a fill in progress).
  g_object_unref(static_cast<ArvGvFakeCamera*>(gv_camera_));
  gv_camera_ = nullptr;
  fake_camera_ = nullptr;
}

bool SimulatedGigeCamera::present() const {
  std::lock_guard lock(mutex_);
  return gv_camera_ != nullptr;
}

void SimulatedGigeCamera::disappear() {
  std::lock_guard lock(mutex_);
  destroy();
}

void SimulatedGigeCamera::reappear() {
  std::lock_guard lock(mutex_);
  if (gv_camera_ == nullptr) create();
}

void SimulatedGigeCamera::set_packet_loss(double ratio, std::uint64_t seed) {
  if (!(ratio >= 0.0 && ratio <= 1.0)) throw std::invalid_argument("camera: packet loss ratio must be in [0, 1]");
  std::lock_guard lock(mutex_);
  packet_loss_ratio_ = ratio;
  g_random_set_seed(static_cast<guint32>(seed));
  if (gv_camera_ != nullptr) g_object_set(static_cast<ArvGvFakeCamera*>(gv_camera_), "gvsp-lost-ratio", ratio, nullptr);
}

void SimulatedGigeCamera::follow_frame_period(void* opaque_camera) {
  // The client sets the frame rate in world time (register 0x1030); the fake camera sleeps in wall time
  // (0x138): keep the two related by the clock's time scale. Done on the fake camera's own thread (from the
  // fill callback, and once at creation): that thread also serves the client's register writes, and the
  // fake camera's register memory has no lock, so another thread reading it would race them. A new rate
  // therefore takes effect from the frame after the next.
  auto* camera = static_cast<ArvFakeCamera*>(opaque_camera);
  const double world_us = read(camera, kCameraFramePeriodWorldUsRegister);
  if (world_us <= 0) return;
  const auto wall_us = static_cast<std::uint32_t>(
      std::max<double>(kMinWallFramePeriodUs, std::lround(world_us / world_.clock().time_scale())));
  if (read(camera, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US) != wall_us) {
    write(camera, ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US, wall_us);
  }
}

void SimulatedGigeCamera::fill(void* opaque_buffer) {
  auto* buffer = static_cast<ArvBuffer*>(opaque_buffer);
  // Runs on the fake camera's thread, under its fill mutex; fake_camera_ cannot go away meanwhile because
  // destroy() waits for this thread.
  auto* camera = static_cast<ArvFakeCamera*>(fake_camera_);
  if (camera == nullptr) return;
  follow_frame_period(camera);
  const auto& sensor = world_.camera_model().image_size();
  const int width = static_cast<int>(read(camera, ARV_FAKE_CAMERA_REGISTER_WIDTH));
  const int height = static_cast<int>(read(camera, ARV_FAKE_CAMERA_REGISTER_HEIGHT));
  const int offset_x = static_cast<int>(read(camera, ARV_FAKE_CAMERA_REGISTER_X_OFFSET));
  const int offset_y = static_cast<int>(read(camera, ARV_FAKE_CAMERA_REGISTER_Y_OFFSET));
  size_t size = 0;
  // The data pointer is the buffer's own memory: Aravis hands it to the fill pattern to be written.
  auto* data = static_cast<std::uint8_t*>(const_cast<void*>(arv_buffer_get_data(buffer, &size)));
  if (data == nullptr || width <= 0 || height <= 0 || offset_x < 0 || offset_y < 0 ||
      offset_x + width > sensor.width_px || offset_y + height > sensor.height_px) {
    return;  // an ROI off the sensor: the frame keeps whatever the buffer held
  }
  FrameExposure exposure;
  exposure.exposure_us = std::max<std::uint32_t>(1, read(camera, ARV_FAKE_CAMERA_REGISTER_EXPOSURE_TIME_US));
  exposure.gain_db = read(camera, kCameraGainCentiDbRegister) / 100.0;
  exposure.laser_on = read(camera, kCameraUserOutputRegister + 0) != 0;
  exposure.light_on = read(camera, kCameraUserOutputRegister + 4) != 0;
  // The frame has just been exposed: it started one exposure ago; it is rendered at mid-exposure and stamped
  // (like a camera without PTP) with its own tick clock at the start of the exposure.
  const double now_s = world_.clock().now_s();
  const double exposure_s = exposure.exposure_us * 1e-6;
  world_.render(now_s - 0.5 * exposure_s, exposure, ImageView{data, width, height, offset_x, offset_y});
  const CameraConfig& config = world_.scene().camera;
  const double camera_time_s = config.clock_offset_s + (1.0 + config.clock_drift_ppm * 1e-6) * (now_s - exposure_s);
  arv_buffer_set_timestamp(buffer, static_cast<guint64>(std::llround(camera_time_s * 1e9)));
  frames_rendered_.fetch_add(1);
}

}  // namespace scancell::simulators
