#include "report/stripe_overlay_picture.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "report/drawing.h"

namespace scancell::report {
namespace {
using namespace drawing;
constexpr int kTitleBand = 60, kTickStrip = 6;
}  // namespace

Picture render_stripe_overlay(const StripeOverlayData& data) {
  data.image.Check();
  const bool per_row = data.scan == optics::StripeScan::kPerRow;
  const int width = data.image.width_px, height = data.image.height_px;
  const int x0 = per_row ? kTickStrip : 0, y0 = kTitleBand + (per_row ? 0 : kTickStrip);
  cv::Mat canvas = blank_canvas(std::max(x0 + width, 640), y0 + height);
  // The frame, grey, 8 bits for display.
  const double mono16_scale = data.image.format == optics::PixelFormat::kMono16 && data.detect_mono16_depth
                                  ? optics::detect_mono16_depth(data.image).scale
                                  : data.mono16_scale;
  cv::Mat frame = canvas(cv::Rect(x0, y0, width, height));
  for (int y = 0; y < height; ++y) {
    cv::Vec3b* out = frame.ptr<cv::Vec3b>(y);
    for (int x = 0; x < width; ++x) {
      double value = data.image.format == optics::PixelFormat::kMono8
                         ? data.image.row<std::uint8_t>(y)[x]
                         : data.image.row<std::uint16_t>(y)[x] / std::max(1e-9, mono16_scale);
      const auto grey = static_cast<std::uint8_t>(std::clamp(value, 0.0, 255.0));
      out[x] = cv::Vec3b(grey, grey, grey);
    }
  }
  int valid = 0, rejected = 0;
  const cv::Vec3b green(0, 255, 0);
  for (std::size_t line = 0; line < data.stripe.size(); ++line) {
    const optics::StripePoint& point = data.stripe[line];
    if (point.valid) {
      ++valid;
      const int x = static_cast<int>(std::lround(point.u_px)), y = static_cast<int>(std::lround(point.v_px));
      if (x >= 0 && y >= 0 && x < width && y < height) frame.at<cv::Vec3b>(y, x) = green;
      continue;
    }
    if (point.rejection == optics::StripeRejection::kTooDim) continue;
    ++rejected;
    // The line's index across the image: its row (per row) or its column (per column).
    const int across = static_cast<int>(std::lround(per_row ? point.v_px : point.u_px));
    const cv::Rect tick =
        per_row ? cv::Rect(0, y0 + across, kTickStrip, 1) : cv::Rect(x0 + across, kTitleBand, 1, kTickStrip);
    if ((tick & cv::Rect(0, 0, canvas.cols, canvas.rows)) == tick) canvas(tick).setTo(cv::Scalar(0, 0, 255));
  }
  put_text(canvas, data.title, 10, 24, 0.65, kInk, 2);
  put_text(canvas,
           std::to_string(valid) + " valid stripe points (green) of " + std::to_string(data.stripe.size()) +
               " lines; " + std::to_string(rejected) + " rejected lines (red ticks); " + std::to_string(width) + " x " +
               std::to_string(height) + " px",
           10, 48, 0.45);
  std::vector<PicturePanel> panels = {{"frame", x0, y0, width, height}};
  panels.push_back(per_row ? PicturePanel{"rejected", 0, y0, kTickStrip, height}
                           : PicturePanel{"rejected", x0, kTitleBand, width, kTickStrip});
  return encode(canvas, std::move(panels));
}

}  // namespace scancell::report
