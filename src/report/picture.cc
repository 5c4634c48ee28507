#include "report/picture.h"

#include <fstream>
#include <stdexcept>

namespace scancell::report {

const PicturePanel& Picture::panel(const std::string& name) const {
  for (const auto& panel : panels) {
    if (panel.name == name) return panel;
  }
  throw std::out_of_range("the picture has no panel '" + name + "'");
}

void write_picture(const std::filesystem::path& path, const Picture& picture) {
  if (picture.png.empty()) throw std::runtime_error("refusing to write an empty picture to " + path.string());
  std::filesystem::path temporary = path;
  temporary += ".tmp";
  {
    std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
    file.write(reinterpret_cast<const char*>(picture.png.data()), static_cast<std::streamsize>(picture.png.size()));
    if (!file.flush()) throw std::runtime_error("cannot write " + temporary.string());
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error)
    throw std::runtime_error("cannot rename " + temporary.string() + " to " + path.string() + ": " + error.message());
}

}  // namespace scancell::report
