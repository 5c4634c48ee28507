#pragma once
// A non-owning view of a monochrome image (GigE Vision Mono8 or Mono16), as the camera driver, the
// simulator and image files hand it over. No OpenCV here: the hot path never builds a cv::Mat.

#include <cstddef>
#include <cstdint>

namespace scancell::optics {

enum class PixelFormat { kMono8, kMono16 };

struct ImageView {
  const std::uint8_t* data = nullptr;
  int width_px = 0;
  int height_px = 0;
  std::ptrdiff_t stride_bytes = 0;  // bytes from one row to the next (>= width * bytes per pixel)
  PixelFormat format = PixelFormat::kMono8;

  int bytes_per_pixel() const { return format == PixelFormat::kMono8 ? 1 : 2; }
  template <typename Pixel>
  const Pixel* row(int y) const {
    return reinterpret_cast<const Pixel*>(data + static_cast<std::ptrdiff_t>(y) * stride_bytes);
  }
  // Throws std::invalid_argument for a null buffer, a non-positive size or a stride shorter than a row.
  void Check() const;
};

}  // namespace scancell::optics
