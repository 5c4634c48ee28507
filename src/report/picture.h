#pragma once
// A rendered picture: its PNG bytes, its size and where its panels are, so that a caller (or a test) can
// tell what is drawn where without decoding the layout from the pixels.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace scancell::report {

struct PicturePanel {
  std::string name;  // e.g. "histogram", "top view"
  int x_px = 0, y_px = 0, width_px = 0, height_px = 0;
};

struct Picture {
  std::vector<std::uint8_t> png;  // the encoded file
  int width_px = 0, height_px = 0;
  std::vector<PicturePanel> panels;
  // The panel of that name; throws std::out_of_range when there is none.
  const PicturePanel& panel(const std::string& name) const;
};

// Writes the PNG next to its final name and renames it into place, so a reader never sees half a file.
// Throws std::runtime_error on an I/O error (with the path).
void write_picture(const std::filesystem::path& path, const Picture& picture);

}  // namespace scancell::report
