#include "report/drawing.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace scancell::report::drawing {

cv::Mat blank_canvas(int width_px, int height_px) {
  if (width_px <= 0 || height_px <= 0) throw std::invalid_argument("a picture needs a positive size");
  return cv::Mat(height_px, width_px, CV_8UC3, kBackground);
}

Picture encode(const cv::Mat& canvas, std::vector<PicturePanel> panels) {
  Picture picture;
  if (!cv::imencode(".png", canvas, picture.png)) throw std::runtime_error("OpenCV could not encode the PNG");
  picture.width_px = canvas.cols;
  picture.height_px = canvas.rows;
  picture.panels = std::move(panels);
  return picture;
}

cv::Rect rect_of(const PicturePanel& panel) { return {panel.x_px, panel.y_px, panel.width_px, panel.height_px}; }

cv::Vec3b colour_for(double t) {
  // OpenCV's Turbo map, looked up once: a perceptually ordered map that stays readable in print.
  static const cv::Mat lut = [] {
    cv::Mat ramp(1, 256, CV_8UC1);
    for (int i = 0; i < 256; ++i) ramp.at<std::uint8_t>(0, i) = static_cast<std::uint8_t>(i);
    cv::Mat coloured;
    cv::applyColorMap(ramp, coloured, cv::COLORMAP_TURBO);
    return coloured;
  }();
  if (!std::isfinite(t)) return {160, 160, 160};
  const int index = static_cast<int>(std::lround(std::clamp(t, 0.0, 1.0) * 255.0));
  return lut.at<cv::Vec3b>(0, index);
}

void put_text(cv::Mat& canvas, const std::string& text, int x_px, int y_px, double scale, const cv::Scalar& colour,
              int thickness) {
  cv::putText(canvas, text, {x_px, y_px}, cv::FONT_HERSHEY_SIMPLEX, scale, colour, thickness, cv::LINE_AA);
}

void draw_panel_frame(cv::Mat& canvas, const PicturePanel& panel, const std::string& title) {
  cv::rectangle(canvas, rect_of(panel), kGrid, 1);
  put_text(canvas, title, panel.x_px, panel.y_px - 8, 0.55, kInk, 1);
}

void draw_colour_bar(cv::Mat& canvas, const cv::Rect& area, double lo, double hi, const std::string& unit) {
  for (int y = 0; y < area.height; ++y) {
    const double t = 1.0 - double(y) / std::max(1, area.height - 1);
    const cv::Vec3b c = colour_for(t);
    cv::line(canvas, {area.x, area.y + y}, {area.x + area.width - 1, area.y + y}, cv::Scalar(c[0], c[1], c[2]));
  }
  cv::rectangle(canvas, area, kInk, 1);
  put_text(canvas, format_number(hi), area.x + area.width + 4, area.y + 10, 0.4);
  put_text(canvas, format_number(lo), area.x + area.width + 4, area.y + area.height, 0.4);
  put_text(canvas, unit, area.x, area.y + area.height + 16, 0.4);
}

std::string format_number(double value, int significant) {
  if (!std::isfinite(value)) return "n/a";
  char text[32];
  const double magnitude = std::abs(value);
  if (magnitude != 0.0 && (magnitude < 1e-3 || magnitude >= 1e6)) {
    std::snprintf(text, sizeof text, "%.*e", std::max(0, significant - 1), value);
  } else {
    // Decimals so that `significant` digits show: 3293 -> "3293", 0.02134 -> "0.0213".
    const int digits_before = magnitude >= 1.0 ? static_cast<int>(std::floor(std::log10(magnitude))) + 1 : 0;
    const int leading_zeros =
        magnitude > 0.0 && magnitude < 1.0 ? -static_cast<int>(std::floor(std::log10(magnitude))) - 1 : 0;
    const int decimals = std::max(0, significant - digits_before + leading_zeros);
    std::snprintf(text, sizeof text, "%.*f", decimals, value);
  }
  return text;
}

void draw_empty_note(cv::Mat& canvas, const PicturePanel& panel, const std::string& note) {
  put_text(canvas, note, panel.x_px + 12, panel.y_px + panel.height_px / 2, 0.5, cv::Scalar(120, 120, 120));
}

}  // namespace scancell::report::drawing
