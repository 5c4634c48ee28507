#include "tool/image_file.h"

#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

namespace scancell::tool {

ImageFile read_image_file(const std::string& path) {
  const cv::Mat image = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (image.empty()) throw std::runtime_error("cannot read image " + path);
  if (image.channels() != 1 || (image.depth() != CV_8U && image.depth() != CV_16U)) {
    throw std::runtime_error("image " + path + " is not a single-channel 8- or 16-bit image (Mono8/Mono16)");
  }
  ImageFile file;
  const size_t row_bytes = static_cast<size_t>(image.cols) * image.elemSize();
  file.pixels.resize(row_bytes * image.rows);
  for (int y = 0; y < image.rows; ++y) std::memcpy(file.pixels.data() + y * row_bytes, image.ptr(y), row_bytes);
  file.view = optics::ImageView{file.pixels.data(), image.cols, image.rows, static_cast<std::ptrdiff_t>(row_bytes),
                                image.depth() == CV_8U ? optics::PixelFormat::kMono8 : optics::PixelFormat::kMono16};
  return file;
}

}  // namespace scancell::tool
