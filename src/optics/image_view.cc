#include "optics/image_view.h"

#include <stdexcept>

namespace scancell::optics {

void ImageView::Check() const {
  if (data == nullptr || width_px <= 0 || height_px <= 0) {
    throw std::invalid_argument("image view: null data or non-positive size");
  }
  if (stride_bytes < static_cast<std::ptrdiff_t>(width_px) * bytes_per_pixel()) {
    throw std::invalid_argument("image view: stride shorter than a row");
  }
}

}  // namespace scancell::optics
