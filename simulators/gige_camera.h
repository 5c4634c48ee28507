#pragma once
// The scanner's camera as a real GigE Vision device: Aravis' in-process fake camera
// (arv_gv_fake_camera_new_full) with our GenICam description (simulators/scancell-sim-camera.xml: laser and
// light switches as UserOutput0/1, SFNC ExposureTime and Gain, the packet size), whose fill callback renders
// each frame from the world at its mid-exposure time and stamps it with the camera's own tick clock.
// Pitfalls handled (gige-camera.md): the buffer is sized from width × height (its reported size is 0), the
// software-trigger tick runs at 1000 Hz, one camera per address, the frame period follows the world clock's
// time scale. Port 3956 is fixed by GigE Vision: a test gives each camera its own address or network
// namespace.

#include <atomic>
#include <cstdint>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>

#include "simulators/world.h"

namespace scancell::simulators {

struct GigeCameraOptions {
  // An interface name ("lo") or its address ("127.0.0.1", "127.0.0.2").
  std::string interface = "127.0.0.1";
  std::string serial = "SIM01";
  // Software-trigger polling frequency of the fake camera (its default, 25 Hz, adds ~40 ms per trigger).
  double trigger_frequency_hz = 1000.0;
  // Frame rate at start (world frames per second).
  double frame_rate_hz = 25.0;
  void Check() const;
};

// Register addresses of our GenICam description that the simulator reads.
inline constexpr std::uint32_t kCameraGainCentiDbRegister = 0x1004;
inline constexpr std::uint32_t kCameraFramePeriodWorldUsRegister = 0x1030;
inline constexpr std::uint32_t kCameraUserOutputRegister = 0x1040;  // + 4 · output index

class SimulatedGigeCamera {
 public:
  // Starts answering at once; throws std::runtime_error when the fake camera cannot be created.
  SimulatedGigeCamera(World& world, const GigeCameraOptions& options);
  ~SimulatedGigeCamera();
  SimulatedGigeCamera(const SimulatedGigeCamera&) = delete;
  SimulatedGigeCamera& operator=(const SimulatedGigeCamera&) = delete;

  bool present() const;
  std::uint64_t frames_rendered() const { return frames_rendered_.load(); }
  const std::string& device_id() const { return device_id_; }

  // Faults: the camera vanishes from the network (as a pulled cable or power loss: discovery and the
  // control channel go silent, the client's heartbeat fails) and comes back with its power-on settings.
  void disappear();
  void reappear();
  // Fault: each GVSP packet (leader, data, trailer) is lost with probability `ratio` in [0, 1], through
  // Aravis' own "gvsp-lost-ratio" property of its fake camera (Aravis 0.8.26), drawn from GLib's global
  // generator, seeded here with `seed`. The fake camera does not serve packet resends, so a frame with a
  // lost packet reaches the client incomplete (ARV_BUFFER_STATUS_MISSING_PACKETS), as on a congested
  // link. Kept across disappear()/reappear(). Throws std::invalid_argument for a ratio outside [0, 1].
  void set_packet_loss(double ratio, std::uint64_t seed);

  // The fill callback's work, public for the benchmark and in-process use.
  void fill(void* buffer);

 private:
  void create();
  void destroy();
  void follow_frame_period(void* fake_camera);  // ArvFakeCamera*, on its own thread

  World& world_;
  GigeCameraOptions options_;
  std::filesystem::path xml_path_;
  std::string device_id_;
  mutable std::mutex mutex_;
  void* gv_camera_ = nullptr;    // ArvGvFakeCamera*
  void* fake_camera_ = nullptr;  // ArvFakeCamera*
  double packet_loss_ratio_ = 0.0;
  std::atomic<std::uint64_t> frames_rendered_{0};
};

// The GenICam description (embedded at build time from simulators/scancell-sim-camera.xml).
extern const char* const kSimulatedCameraGenicamXml;

}  // namespace scancell::simulators
