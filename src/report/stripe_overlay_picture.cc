#include "report/stripe_overlay_picture.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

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

Picture render_stripe_preview(const StripeOverlayData& data, int max_width_px, int max_height_px) {
  data.image.Check();
  if (max_width_px < 16 || max_height_px < 16) {
    throw std::invalid_argument("stripe preview: the largest size must be at least 16 x 16 px");
  }
  const int width = data.image.width_px, height = data.image.height_px;
  const double scale = std::min({1.0, double(max_width_px) / width, double(max_height_px) / height});
  const int out_width = std::max(1, static_cast<int>(std::lround(width * scale)));
  const int out_height = std::max(1, static_cast<int>(std::lround(height * scale)));
  // The frame as 8 bits, then scaled once (area averaging keeps a thin stripe visible when shrunk).
  const double mono16_scale = data.image.format == optics::PixelFormat::kMono16 && data.detect_mono16_depth
                                  ? optics::detect_mono16_depth(data.image).scale
                                  : data.mono16_scale;
  cv::Mat grey(height, width, CV_8UC1);
  for (int y = 0; y < height; ++y) {
    std::uint8_t* out = grey.ptr<std::uint8_t>(y);
    if (data.image.format == optics::PixelFormat::kMono8) {
      std::copy_n(data.image.row<std::uint8_t>(y), width, out);
      continue;
    }
    const std::uint16_t* in = data.image.row<std::uint16_t>(y);
    for (int x = 0; x < width; ++x) {
      out[x] = static_cast<std::uint8_t>(std::clamp(in[x] / std::max(1e-9, mono16_scale), 0.0, 255.0));
    }
  }
  cv::Mat small;
  if (out_width == width && out_height == height) {
    small = grey;
  } else {
    cv::resize(grey, small, cv::Size(out_width, out_height), 0, 0, cv::INTER_AREA);
  }
  cv::Mat canvas;
  cv::cvtColor(small, canvas, cv::COLOR_GRAY2BGR);
  const cv::Vec3b green(0, 255, 0);
  for (const optics::StripePoint& point : data.stripe) {
    if (!point.valid) continue;
    // Pixel centres: the image's pixel (i, j) covers [i - 0.5, i + 0.5] (camera_model.h).
    const int x = static_cast<int>(std::floor((point.u_px + 0.5) * scale));
    const int y = static_cast<int>(std::floor((point.v_px + 0.5) * scale));
    if (x >= 0 && y >= 0 && x < out_width && y < out_height) canvas.at<cv::Vec3b>(y, x) = green;
  }
  return encode(canvas, {{"frame", 0, 0, out_width, out_height}});
}

}  // namespace scancell::report
