#include "report/scan_preview_picture.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <opencv2/imgproc.hpp>

#include "report/drawing.h"

namespace scancell::report {
namespace {

using namespace drawing;
using geometry::Vector3;

constexpr int kWidth = 1380, kHeight = 560;

// One orthographic view: the two picture axes and the viewing depth (larger = nearer the viewer), as
// indices into a point with a sign.
struct ViewAxes {
  const char* name;
  int right, up, toward;  // coordinate index
  double right_sign, up_sign, toward_sign;
  const char* right_label;
  const char* up_label;
};

const ViewAxes kViews[] = {{"top view", 0, 1, 2, 1.0, 1.0, 1.0, "x", "y"},
                           {"front view", 0, 2, 1, 1.0, 1.0, -1.0, "x", "z"},
                           {"side view", 1, 2, 0, 1.0, 1.0, 1.0, "y", "z"}};

void render_view(cv::Mat& canvas, const PicturePanel& panel, const ViewAxes& axes, const std::vector<Vector3>& points,
                 const std::vector<double>& colour_values, double lo, double hi, const std::string& frame) {
  draw_panel_frame(canvas, panel, std::string(axes.name) + " (" + frame + " frame)");
  if (points.empty()) return draw_empty_note(canvas, panel, "no points");
  double min_r = 1e300, max_r = -1e300, min_u = 1e300, max_u = -1e300;
  for (const auto& p : points) {
    const double r = axes.right_sign * p[axes.right], u = axes.up_sign * p[axes.up];
    min_r = std::min(min_r, r), max_r = std::max(max_r, r), min_u = std::min(min_u, u), max_u = std::max(max_u, u);
  }
  // The drawing area: a margin all round and a strip at the bottom for the scale bar.
  const int margin = 14, scale_bar_strip = 26;
  const double span = std::max({max_r - min_r, max_u - min_u, 1e-6});
  const double area_w = panel.width_px - 2.0 * margin, area_h = panel.height_px - 2.0 * margin - scale_bar_strip;
  const double scale =
      std::min(area_w / std::max(max_r - min_r, span * 1e-3), area_h / std::max(max_u - min_u, span * 1e-3));
  const int w = panel.width_px, h = panel.height_px;
  std::vector<float> depth(static_cast<std::size_t>(w) * h, -std::numeric_limits<float>::infinity());
  std::vector<cv::Vec3b> colour(depth.size(), cv::Vec3b(255, 255, 255));
  const double offset_r = margin + 0.5 * (area_w - (max_r - min_r) * scale);
  const double offset_u = margin + scale_bar_strip + 0.5 * (area_h - (max_u - min_u) * scale);
  // Splats about as wide as the points' spacing on screen (from the covered area), so a surface reads as
  // closed without blurring a dense cloud: 1x1 to 7x7 pixels.
  const double covered_px = std::max(1.0, (max_r - min_r) * (max_u - min_u) * scale * scale);
  const double spacing_px = std::sqrt(covered_px / points.size());
  const int radius = std::clamp(static_cast<int>(std::lround(0.6 * spacing_px)), 0, 3);
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Vector3& p = points[i];
    const int x = static_cast<int>(offset_r + (axes.right_sign * p[axes.right] - min_r) * scale);
    const int y = h - 1 - static_cast<int>(offset_u + (axes.up_sign * p[axes.up] - min_u) * scale);
    const float toward = static_cast<float>(axes.toward_sign * p[axes.toward]);
    const cv::Vec3b c = colour_for((colour_values[i] - lo) / (hi - lo));
    for (int dy = -radius; dy <= radius; ++dy) {
      for (int dx = -radius; dx <= radius; ++dx) {
        const int xx = x + dx, yy = y + dy;
        if (xx < 0 || yy < 0 || xx >= w || yy >= h) continue;
        const std::size_t k = static_cast<std::size_t>(yy) * w + xx;
        if (toward > depth[k]) {
          depth[k] = toward;
          colour[k] = c;
        }
      }
    }
  }
  // Shade by the z-buffer's slope so surfaces read as surfaces: darker where the depth falls away.
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const std::size_t k = static_cast<std::size_t>(y) * w + x;
      if (!std::isfinite(depth[k])) continue;
      double shade = 1.0;
      if (x + 1 < w && std::isfinite(depth[k + 1])) {
        shade = std::clamp(1.0 - 0.3 * std::abs(depth[k + 1] - depth[k]) * scale / 4.0, 0.7, 1.0);
      }
      const cv::Vec3b c = colour[k];
      canvas.at<cv::Vec3b>(panel.y_px + y, panel.x_px + x) =
          cv::Vec3b(static_cast<std::uint8_t>(c[0] * shade), static_cast<std::uint8_t>(c[1] * shade),
                    static_cast<std::uint8_t>(c[2] * shade));
    }
  }
  // A scale bar: a round length near a fifth of the view.
  const double target_mm = span / 5.0;
  const double step = std::pow(10.0, std::floor(std::log10(target_mm)));
  const double bar_mm = target_mm >= 5 * step ? 5 * step : target_mm >= 2 * step ? 2 * step : step;
  const int bar_px = static_cast<int>(bar_mm * scale);
  const cv::Point start(panel.x_px + 10, panel.y_px + h - 10);
  cv::line(canvas, start, start + cv::Point(bar_px, 0), kInk, 2);
  put_text(canvas, format_number(bar_mm) + " mm   (right: " + axes.right_label + ", up: " + axes.up_label + ")",
           start.x, start.y - 6, 0.4);
}

}  // namespace

Picture render_scan_preview(const ScanPreviewData& data) {
  const bool by_truth = !data.distance_to_truth_mm.empty();
  if (by_truth && data.distance_to_truth_mm.size() != data.points_mm.size()) {
    throw std::invalid_argument("scan preview: " + std::to_string(data.distance_to_truth_mm.size()) +
                                " distances for " + std::to_string(data.points_mm.size()) + " points");
  }
  // Thin evenly to at most max_points, dropping non-finite points.
  const std::size_t stride = std::max<std::size_t>(
      1, (data.points_mm.size() + data.max_points - 1) / std::max<std::size_t>(1, data.max_points));
  std::vector<Vector3> points;
  std::vector<double> values;
  for (std::size_t i = 0; i < data.points_mm.size(); i += stride) {
    const Vector3& p = data.points_mm[i];
    if (!p.allFinite()) continue;
    const double value = by_truth ? std::abs(data.distance_to_truth_mm[i]) : p.z();
    if (!std::isfinite(value)) continue;
    points.push_back(p);
    values.push_back(value);
  }
  double lo = 0.0, hi = 1.0;
  if (!values.empty()) {
    std::vector<double> sorted = values;
    std::sort(sorted.begin(), sorted.end());
    // Height: the 1–99 % range; distance: 0 to the 99th percentile (|d|), so one stray point does not wash it out.
    lo = by_truth ? 0.0 : sorted[static_cast<std::size_t>(0.01 * (sorted.size() - 1))];
    hi = sorted[static_cast<std::size_t>(0.99 * (sorted.size() - 1))];
    if (hi - lo < 1e-9) hi = lo + 1e-3;
  }
  cv::Mat canvas = blank_canvas(kWidth, kHeight);
  put_text(canvas, data.title, 20, 34, 0.9, kInk, 2);
  std::string counts = std::to_string(data.points_mm.size()) + " points";
  if (stride > 1) counts += " (every " + std::to_string(stride) + "th drawn)";
  put_text(canvas, counts, 20, 60, 0.5);
  int y = 80;
  for (const auto& line : data.summary_lines) {
    if (y > 100) break;
    put_text(canvas, line, 20, y, 0.5);
    y += 20;
  }
  const int top = 130, panel_w = 400, panel_h = kHeight - top - 20;
  std::vector<PicturePanel> panels;
  for (int v = 0; v < 3; ++v) panels.push_back({kViews[v].name, 20 + v * (panel_w + 20), top, panel_w, panel_h});
  for (int v = 0; v < 3; ++v) render_view(canvas, panels[v], kViews[v], points, values, lo, hi, data.frame);
  const cv::Rect bar(20 + 3 * (panel_w + 20) + 10, top + 20, 18, panel_h - 80);
  draw_colour_bar(canvas, bar, lo, hi, by_truth ? "mm to true" : "z, mm");
  if (by_truth) put_text(canvas, "surface", bar.x, bar.y + bar.height + 32, 0.4);
  panels.push_back({"colour bar", bar.x, bar.y, bar.width, bar.height});
  return encode(canvas, std::move(panels));
}

}  // namespace scancell::report
