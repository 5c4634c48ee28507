#pragma once
// The camera interface (gige-camera.md): configure with read-back, stream into a bounded queue, software
// trigger for stop-and-go, the laser and light switched through camera outputs. Every frame carries the
// host-monotonic time of its mid-exposure and its own counters. Implementations: drivers/aravis (GigE
// Vision) and the simulators.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "drivers/device.h"

namespace scancell::drivers {

enum class PixelFormat { mono8, mono12, mono16 };
const char* pixel_format_name(PixelFormat format);  // SFNC name: "Mono8", "Mono12", "Mono16"
int bytes_per_pixel(PixelFormat format);            // 1 or 2 (Mono12 unpacked in 16 bits)

enum class TriggerMode {
  free_run,  // the camera runs at its frame rate (continuous scans)
  software,  // one frame per trigger_frame() (stop-and-go scans)
};

// What configure() sets. A width or height of 0 means the sensor's full size; a packet size of 0 leaves
// the negotiated size alone; a frame rate of 0 leaves the rate to the camera (flat out).
struct CameraSettings {
  int width = 0;
  int height = 0;
  int offset_x = 0;
  int offset_y = 0;
  PixelFormat pixel_format = PixelFormat::mono8;
  double exposure_us = 1000.0;
  double gain = 0.0;  // the camera's Gain (dB for SFNC cameras, raw units for those with GainRaw only)
  double frame_rate_hz = 0.0;
  TriggerMode trigger_mode = TriggerMode::free_run;
  int packet_size_bytes = 0;   // GevSCPSPacketSize
  int packet_delay_ticks = 0;  // GevSCPD, inter-packet delay in the camera's timestamp ticks

  // Throws std::invalid_argument naming the field that is out of range.
  void Check() const;
};

// What configure() found after setting: the values read back, and one warning per value the camera
// changed (rounded to an increment, clamped to a range).
struct CameraConfigureReport {
  CameraSettings applied;
  std::vector<std::string> warnings;
};

struct Frame {
  // Counts frames delivered by this camera object since it was created, from 0; never wraps.
  std::uint64_t frame_index = 0;
  // The camera's frame id unwrapped to 64 bits (GVSP ids are 16 bit): gaps in it are lost frames.
  std::uint64_t camera_frame_id = 0;
  // Middle of the exposure on the host's monotonic clock (host_monotonic_s()), mapped from the camera's
  // time stamp through a ClockMapper, never the time the frame arrived.
  double mid_exposure_time_s = 0.0;
  // The camera's own time stamp of the frame, in seconds of the camera's clock.
  double camera_time_s = 0.0;
  double exposure_us = 0.0;
  int width = 0;
  int height = 0;
  // Where the frame's first pixel lies on the sensor (the region of interest's offset): image coordinates
  // of the sensor, which the calibration uses, are these plus the frame's own.
  int offset_x = 0;
  int offset_y = 0;
  PixelFormat pixel_format = PixelFormat::mono8;
  // Row-major, rows packed (stride = width × bytes_per_pixel), little-endian for 16-bit formats.
  std::vector<std::uint8_t> pixels;
};

struct CameraStatistics {
  std::uint64_t frames_delivered = 0;   // complete frames handed to the caller's queue
  std::uint64_t frames_incomplete = 0;  // frames that arrived with missing packets (dropped, counted)
  std::uint64_t frames_lost = 0;        // frame ids that never arrived (gaps in the unwrapped id)
  std::uint64_t frames_dropped = 0;     // complete frames dropped because the caller's queue was full
  std::uint64_t buffer_underruns = 0;   // frames the transport dropped because no buffer was free
  // GigE Vision: packets asked for again and received, and packets that never came (after resends): a
  // missing packet makes its frame incomplete. 0 for cameras without a packet stream.
  std::uint64_t packets_resent = 0;
  std::uint64_t packets_missing = 0;
  // Stream packets the host's kernel threw away because the receive socket's buffer was full (the receiver
  // fell behind a burst, or the buffer is smaller than one): one cause of packets_missing. 0 where not known.
  std::uint64_t packets_dropped_by_receive_buffer = 0;
  // The last stream's receive buffer (plain UDP socket; 0 where not known or not used): what the driver asked
  // for (a burst of frames, or the configured size), the host's ceiling for it (net.core.rmem_max), and what
  // the socket reports (the kernel doubles what it grants, for its own per-packet overhead).
  std::uint64_t receive_buffer_wanted_bytes = 0;
  std::uint64_t receive_buffer_ceiling_bytes = 0;
  std::uint64_t receive_buffer_bytes = 0;
  // The nice level the transport's receiver thread runs at, as read back at its start; nothing where unknown.
  std::optional<int> receive_thread_nice;
};

enum class CameraOutput {
  laser,  // the scanner's laser line
  light,  // the illumination for the calibration block
};

class Camera : public Device {
 public:
  // Sets every feature of `settings` and reads each back (gige-camera.md). Not while streaming.
  virtual CameraConfigureReport configure(const CameraSettings& settings, Deadline deadline) = 0;
  // The settings in force (as read back by the last configure()).
  virtual CameraSettings settings() const = 0;

  // Starts acquisition into the bounded queue; frames come out of wait_frame(). Idempotent.
  virtual void start_stream(Deadline deadline) = 0;
  // Stops acquisition and drops queued frames. Idempotent; does not throw on a lost link.
  virtual void stop_stream(Deadline deadline) = 0;
  virtual bool streaming() const = 0;
  // The oldest queued frame, or nothing when none came before the deadline. Throws DeviceError(link_lost)
  // when the camera was lost while streaming.
  virtual std::optional<Frame> wait_frame(Deadline deadline) = 0;
  // Stop-and-go: with the stream started in TriggerMode::software, sends one software trigger and waits for
  // the frame it produced (frames queued before the trigger are dropped). Throws DeviceError(timeout) when
  // no frame comes before the deadline.
  virtual Frame trigger_frame(Deadline deadline) = 0;

  // Switches the laser or the light through the camera output configured for it.
  virtual void set_output(CameraOutput output, bool on, Deadline deadline) = 0;

  virtual CameraStatistics statistics() const = 0;

 protected:
  using Device::Device;
};

}  // namespace scancell::drivers
