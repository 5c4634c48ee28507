#include "report/calibration_report_picture.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "report/drawing.h"

namespace scancell::report {
namespace {

using namespace drawing;

constexpr int kWidth = 1280, kHeight = 960;
const cv::Scalar kBarColour{190, 120, 40};   // blue (BGR)
const cv::Scalar kPoseColour{40, 140, 230};  // orange
const cv::Scalar kSigmaColour{90, 170, 60};  // green

double rms_of(const std::vector<double>& values) {
  double sum = 0.0;
  for (const double v : values) sum += v * v;
  return values.empty() ? 0.0 : std::sqrt(sum / values.size());
}

void draw_histogram(cv::Mat& canvas, const PicturePanel& panel, const CalibrationReportData& data) {
  draw_panel_frame(canvas, panel, "residuals (" + std::to_string(data.residuals.size()) + " points)");
  if (data.residuals.empty()) return draw_empty_note(canvas, panel, "no residuals");
  // The range covers 99.5 % of the points so one outlier does not squash the rest; the rest are counted.
  std::vector<double> sorted = data.residuals;
  std::sort(sorted.begin(), sorted.end());
  const auto at = [&](double q) { return sorted[static_cast<std::size_t>(q * (sorted.size() - 1))]; };
  double lo = at(0.0025), hi = at(0.9975);
  if (hi - lo < 1e-12) {
    lo -= 0.5 * std::max(1e-6, std::abs(lo));
    hi += 0.5 * std::max(1e-6, std::abs(hi));
  }
  constexpr int kBins = 40;
  std::vector<int> counts(kBins, 0);
  int outside = 0;
  for (const double r : data.residuals) {
    const int bin = static_cast<int>(std::floor((r - lo) / (hi - lo) * kBins));
    if (bin < 0 || bin >= kBins) {
      if (r == hi)
        ++counts[kBins - 1];
      else
        ++outside;
      continue;
    }
    ++counts[bin];
  }
  const int max_count = std::max(1, *std::max_element(counts.begin(), counts.end()));
  const cv::Rect plot(panel.x_px + 50, panel.y_px + 15, panel.width_px - 70, panel.height_px - 60);
  cv::line(canvas, {plot.x, plot.y + plot.height}, {plot.x + plot.width, plot.y + plot.height}, kInk);
  cv::line(canvas, {plot.x, plot.y}, {plot.x, plot.y + plot.height}, kInk);
  const double bin_width = double(plot.width) / kBins;
  for (int b = 0; b < kBins; ++b) {
    const int bar = static_cast<int>(std::lround(double(counts[b]) / max_count * (plot.height - 2)));
    if (bar == 0) continue;
    const int x0 = plot.x + static_cast<int>(b * bin_width) + 1;
    const int x1 = plot.x + static_cast<int>((b + 1) * bin_width) - 1;
    cv::rectangle(canvas, cv::Point(x0, plot.y + plot.height - bar),
                  cv::Point(std::max(x0, x1), plot.y + plot.height - 1), kBarColour, cv::FILLED);
  }
  if (lo < 0.0 && hi > 0.0) {  // the zero line
    const int x = plot.x + static_cast<int>(std::lround(-lo / (hi - lo) * plot.width));
    cv::line(canvas, {x, plot.y}, {x, plot.y + plot.height}, kInk, 1, cv::LINE_4);
  }
  put_text(canvas, format_number(lo), plot.x - 10, plot.y + plot.height + 16, 0.4);
  put_text(canvas, format_number(hi) + " " + data.residual_unit, plot.x + plot.width - 70, plot.y + plot.height + 16,
           0.4);
  put_text(canvas, std::to_string(max_count), panel.x_px + 6, plot.y + 10, 0.4);
  std::string note = "RMS " + format_number(rms_of(data.residuals)) + " " + data.residual_unit;
  if (outside) note += ", " + std::to_string(outside) + " outside the range shown";
  put_text(canvas, note, plot.x + 8, plot.y + plot.height + 36, 0.45);
}

void draw_per_pose(cv::Mat& canvas, const PicturePanel& panel, const CalibrationReportData& data) {
  draw_panel_frame(canvas, panel, data.per_pose_title);
  if (data.per_pose.empty()) return draw_empty_note(canvas, panel, "no poses");
  double max_rms = 0.0;
  for (const auto& pose : data.per_pose) max_rms = std::max(max_rms, pose.rms);
  if (max_rms <= 0.0) max_rms = 1.0;
  const cv::Rect plot(panel.x_px + 60, panel.y_px + 15, panel.width_px - 80, panel.height_px - 60);
  cv::line(canvas, {plot.x, plot.y + plot.height}, {plot.x + plot.width, plot.y + plot.height}, kInk);
  cv::line(canvas, {plot.x, plot.y}, {plot.x, plot.y + plot.height}, kInk);
  const std::size_t n = data.per_pose.size();
  const double slot = double(plot.width) / n;
  const std::size_t label_every = std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(n * 40.0 / plot.width)));
  for (std::size_t i = 0; i < n; ++i) {
    const int bar = static_cast<int>(std::lround(data.per_pose[i].rms / max_rms * (plot.height - 2)));
    const int x0 = plot.x + static_cast<int>(i * slot) + 1;
    const int x1 = plot.x + static_cast<int>((i + 1) * slot) - 1;
    if (bar > 0) {
      cv::rectangle(canvas, cv::Point(x0, plot.y + plot.height - bar),
                    cv::Point(std::max(x0, x1), plot.y + plot.height - 1), kPoseColour, cv::FILLED);
    }
    if (i % label_every == 0) put_text(canvas, data.per_pose[i].label, x0, plot.y + plot.height + 14, 0.35);
  }
  put_text(canvas, format_number(max_rms), panel.x_px + 4, plot.y + 10, 0.4);
  put_text(canvas, data.residual_unit, panel.x_px + 4, plot.y + 26, 0.4);
  put_text(canvas, std::to_string(n) + " poses", plot.x + 8, plot.y + plot.height + 36, 0.45);
}

void draw_image_residuals(cv::Mat& canvas, const PicturePanel& panel, const CalibrationReportData& data) {
  draw_panel_frame(canvas, panel, data.image_residual_title);
  if (data.image_residuals.empty() || data.image_width_px <= 0 || data.image_height_px <= 0) {
    return draw_empty_note(canvas, panel, "no stripe points with an image position");
  }
  // The image rectangle, scaled to fit the panel with room for the colour bar.
  const double scale =
      std::min(double(panel.width_px - 110) / data.image_width_px, double(panel.height_px - 30) / data.image_height_px);
  const cv::Rect image(panel.x_px + 10, panel.y_px + 10, static_cast<int>(data.image_width_px * scale),
                       static_cast<int>(data.image_height_px * scale));
  cv::rectangle(canvas, image, cv::Scalar(235, 235, 235), cv::FILLED);
  cv::rectangle(canvas, image, kInk, 1);
  std::vector<double> magnitudes;
  bool signed_values = false;
  for (const auto& r : data.image_residuals) {
    magnitudes.push_back(std::abs(r.residual));
    signed_values |= r.residual < 0.0;
  }
  std::sort(magnitudes.begin(), magnitudes.end());
  const double limit = std::max(1e-12, magnitudes[static_cast<std::size_t>(0.99 * (magnitudes.size() - 1))]);
  const double lo = signed_values ? -limit : 0.0, hi = limit;
  for (const auto& r : data.image_residuals) {
    const int x = image.x + static_cast<int>(r.u_px * scale), y = image.y + static_cast<int>(r.v_px * scale);
    if (!image.contains({x, y})) continue;
    const cv::Vec3b c = colour_for((r.residual - lo) / (hi - lo));
    cv::rectangle(canvas, cv::Point(x - 1, y - 1), cv::Point(x + 1, y + 1), cv::Scalar(c[0], c[1], c[2]), cv::FILLED);
  }
  draw_colour_bar(canvas, {image.x + image.width + 20, image.y, 16, image.height}, lo, hi, data.image_residual_unit);
  put_text(canvas, std::to_string(data.image_width_px) + " x " + std::to_string(data.image_height_px) + " px", image.x,
           image.y + image.height + 16, 0.4);
}

void draw_parameters(cv::Mat& canvas, const PicturePanel& panel, const CalibrationReportData& data) {
  draw_panel_frame(canvas, panel, "parameters and their 1-sigma uncertainty");
  if (data.parameters.empty()) return draw_empty_note(canvas, panel, "no parameters");
  const int row_height = std::clamp((panel.height_px - 50) / static_cast<int>(data.parameters.size() + 1), 14, 24);
  const int x_name = panel.x_px + 10, x_value = panel.x_px + 140, x_sigma = panel.x_px + 270, x_bar = panel.x_px + 370;
  const int bar_width = panel.x_px + panel.width_px - 10 - x_bar;
  int y = panel.y_px + row_height;
  put_text(canvas, "parameter", x_name, y, 0.45, kInk, 2);
  put_text(canvas, "value", x_value, y, 0.45, kInk, 2);
  put_text(canvas, "1 sigma", x_sigma, y, 0.45, kInk, 2);
  put_text(canvas, "bar: against the largest of its unit", x_bar, y, 0.38);
  for (const auto& p : data.parameters) {
    y += row_height;
    if (y > panel.y_px + panel.height_px - 30) break;
    put_text(canvas, p.name, x_name, y, 0.45);
    put_text(canvas, format_number(p.value, 5) + " " + p.unit, x_value, y, 0.45);
    if (!std::isfinite(p.sigma)) {
      put_text(canvas, "not estimated", x_sigma, y, 0.42, cv::Scalar(120, 120, 120));
      continue;
    }
    put_text(canvas, format_number(p.sigma) + " " + p.unit, x_sigma, y, 0.45);
    double largest = 0.0;
    for (const auto& q : data.parameters) {
      if (q.unit == p.unit && std::isfinite(q.sigma)) largest = std::max(largest, q.sigma);
    }
    const int length = largest > 0.0 ? std::max(1, static_cast<int>(std::lround(p.sigma / largest * bar_width))) : 1;
    cv::rectangle(canvas, cv::Point(x_bar, y - row_height + 6), cv::Point(x_bar + length, y - 2), kSigmaColour,
                  cv::FILLED);
  }
  if (!data.parameter_note.empty()) {
    put_text(canvas, data.parameter_note, x_name, panel.y_px + panel.height_px - 10, 0.4, cv::Scalar(90, 90, 90));
  }
}

}  // namespace

Picture render_calibration_report(const CalibrationReportData& data) {
  for (const double r : data.residuals) {
    if (!std::isfinite(r)) throw std::invalid_argument("calibration report: a residual is not finite");
  }
  for (const auto& r : data.image_residuals) {
    if (!std::isfinite(r.residual) || !std::isfinite(r.u_px) || !std::isfinite(r.v_px)) {
      throw std::invalid_argument("calibration report: an image residual is not finite");
    }
  }
  cv::Mat canvas = blank_canvas(kWidth, kHeight);
  put_text(canvas, data.title, 20, 34, 0.9, kInk, 2);
  int y = 60;
  for (const auto& line : data.summary_lines) {
    if (y > 118) break;  // room for four lines
    put_text(canvas, line, 20, y, 0.5);
    y += 20;
  }
  const int top = 160, half_w = (kWidth - 60) / 2, half_h = (kHeight - top - 60) / 2;
  std::vector<PicturePanel> panels = {{"histogram", 20, top, half_w, half_h},
                                      {"per pose", 40 + half_w, top, half_w, half_h},
                                      {"image residuals", 20, top + half_h + 40, half_w, half_h},
                                      {"parameters", 40 + half_w, top + half_h + 40, half_w, half_h}};
  draw_histogram(canvas, panels[0], data);
  draw_per_pose(canvas, panels[1], data);
  draw_image_residuals(canvas, panels[2], data);
  draw_parameters(canvas, panels[3], data);
  return encode(canvas, std::move(panels));
}

}  // namespace scancell::report
