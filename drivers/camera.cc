#include "drivers/camera.h"

#include <cmath>
#include <stdexcept>

namespace scancell::drivers {

const char* pixel_format_name(PixelFormat format) {
  switch (format) {
    case PixelFormat::mono8:
      return "Mono8";
    case PixelFormat::mono12:
      return "Mono12";
    case PixelFormat::mono16:
      return "Mono16";
  }
  return "unknown";
}

int bytes_per_pixel(PixelFormat format) { return format == PixelFormat::mono8 ? 1 : 2; }

void CameraSettings::Check() const {
  auto require = [](bool condition, const char* message) {
    if (!condition) throw std::invalid_argument(std::string("camera settings: ") + message);
  };
  require(width >= 0 && height >= 0, "width and height must be >= 0 (0 = full sensor)");
  require(offset_x >= 0 && offset_y >= 0, "offset_x and offset_y must be >= 0");
  require(std::isfinite(exposure_us) && exposure_us > 0.0, "exposure_us must be > 0");
  require(std::isfinite(gain) && gain >= 0.0, "gain must be >= 0");
  require(std::isfinite(frame_rate_hz) && frame_rate_hz >= 0.0, "frame_rate_hz must be >= 0 (0 = camera's)");
  require(packet_size_bytes == 0 || (packet_size_bytes >= 576 && packet_size_bytes <= 16384),
          "packet_size_bytes must be 0 (negotiated) or 576..16384");
  require(packet_delay_ticks >= 0, "packet_delay_ticks must be >= 0");
}

}  // namespace scancell::drivers
