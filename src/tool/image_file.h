#pragma once
// Image files (PNG, PGM, TIFF: whatever OpenCV's imgcodecs reads) as Mono8 or Mono16 views, for the
// offline subcommands. Colour images are refused: a scanner camera is monochrome.

#include <cstdint>
#include <string>
#include <vector>

#include "optics/image_view.h"

namespace scancell::tool {

struct ImageFile {
  std::vector<std::uint8_t> pixels;  // row-major, no padding
  optics::ImageView view;            // into `pixels`
};

// Throws std::runtime_error when the file cannot be read or is not 8- or 16-bit single-channel.
ImageFile read_image_file(const std::string& path);

}  // namespace scancell::tool
