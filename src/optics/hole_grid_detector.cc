#include "optics/hole_grid_detector.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <deque>
#include <map>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace scancell::optics {
namespace {

cv::Mat to_mono8(const ImageView& image, int mono16_shift) {
  if (image.format == PixelFormat::kMono8) {
    return cv::Mat(image.height_px, image.width_px, CV_8UC1, const_cast<std::uint8_t*>(image.data),
                   static_cast<size_t>(image.stride_bytes));
  }
  const cv::Mat wide(image.height_px, image.width_px, CV_16UC1, const_cast<std::uint8_t*>(image.data),
                     static_cast<size_t>(image.stride_bytes));
  cv::Mat narrow;
  wide.convertTo(narrow, CV_8U, 1.0 / (1 << mono16_shift));
  return narrow;
}

double median(std::vector<double> values) {
  const size_t middle = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + middle, values.end());
  return values[middle];
}

}  // namespace

void HoleGridDetectorOptions::Check() const {
  if (threshold < 0 || threshold > 255 || !(min_area_px > 0.0) || !(max_area_px > min_area_px) || !(area_ratio > 1.0) ||
      !(x_axis_in_image.norm() > 0.0) || !(y_axis_in_image.norm() > 0.0) || mono16_shift < 0 || mono16_shift > 8) {
    throw std::invalid_argument(
        "hole grid options: threshold in [0, 255], 0 < min_area_px < max_area_px, area_ratio > 1, non-zero axis "
        "directions, mono16_shift in [0, 8]");
  }
  const double cosine = x_axis_in_image.normalized().dot(y_axis_in_image.normalized());
  if (std::abs(cosine) > 0.5)
    throw std::invalid_argument("hole grid options: the X and Y image directions are not distinct");
}

HoleGridDetection detect_hole_grid(const ImageView& image, const HoleGridDetectorOptions& options) {
  image.Check();
  options.Check();
  const cv::Mat gray = to_mono8(image, options.mono16_shift);
  HoleGridDetection result;

  // Threshold: holes become foreground (255).
  cv::Mat mask;
  const int type = options.dark_holes ? cv::THRESH_BINARY_INV : cv::THRESH_BINARY;
  const double level =
      cv::threshold(gray, mask, options.threshold, 255, type | (options.threshold == 0 ? cv::THRESH_OTSU : 0));
  result.threshold = static_cast<int>(level);
  cv::Mat labels, stats, centroids;
  const int count = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);

  struct Blob {
    Eigen::Vector2d centroid;
    double area;
  };
  std::vector<Blob> blobs;
  for (int label = 1; label < count; ++label) {
    const int x = stats.at<int>(label, cv::CC_STAT_LEFT), y = stats.at<int>(label, cv::CC_STAT_TOP);
    const int w = stats.at<int>(label, cv::CC_STAT_WIDTH), h = stats.at<int>(label, cv::CC_STAT_HEIGHT);
    const double area = stats.at<int>(label, cv::CC_STAT_AREA);
    if (area < options.min_area_px || area > options.max_area_px) continue;
    ++result.blobs;
    if (x <= 0 || y <= 0 || x + w >= image.width_px || y + h >= image.height_px) {
      ++result.rejected_border;
      continue;
    }
    // Grey-level weighted centroid over the blob grown by 2 px, weights = contrast against the level:
    // the edge pixels' partial coverage counts, which the binary centroid throws away.
    const int x0 = std::max(0, x - 2), y0 = std::max(0, y - 2);
    const int x1 = std::min(image.width_px - 1, x + w + 1), y1 = std::min(image.height_px - 1, y + h + 1);
    double sum = 0.0, sum_u = 0.0, sum_v = 0.0;
    for (int v = y0; v <= y1; ++v) {
      const std::uint8_t* row = gray.ptr<std::uint8_t>(v);
      const int* label_row = labels.ptr<int>(v);
      for (int u = x0; u <= x1; ++u) {
        // Only this blob and the background ring around it (never a neighbour hole).
        if (label_row[u] != label && label_row[u] != 0) continue;
        const double contrast = options.dark_holes ? level - row[u] : row[u] - level;
        const double weight = label_row[u] == label ? std::max(contrast, 0.0) + 1.0 : std::max(contrast, 0.0);
        sum += weight;
        sum_u += weight * u;
        sum_v += weight * v;
      }
    }
    if (sum <= 0.0) continue;
    blobs.push_back({Eigen::Vector2d(sum_u / sum, sum_v / sum), area});
  }
  if (blobs.size() < 4)
    throw std::runtime_error("hole grid: fewer than 4 holes found (threshold " + std::to_string(result.threshold) +
                             ")");
  std::vector<double> areas;
  for (const auto& blob : blobs) areas.push_back(blob.area);
  const double median_area = median(areas);
  std::vector<Blob> holes;
  for (const auto& blob : blobs) {
    if (blob.area < median_area / options.area_ratio || blob.area > median_area * options.area_ratio) {
      ++result.rejected_area;
    } else {
      holes.push_back(blob);
    }
  }
  const size_t n = holes.size();
  if (n < 4) throw std::runtime_error("hole grid: fewer than 4 holes of a common size");

  // Grid steps: nearest-neighbour vectors that point along the configured image directions.
  std::vector<double> nearest(n, std::numeric_limits<double>::infinity());
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < n; ++j) {
      if (i != j) nearest[i] = std::min(nearest[i], (holes[i].centroid - holes[j].centroid).norm());
    }
  }
  const double pitch_px = median(nearest);
  auto mean_step = [&](const Eigen::Vector2d& axis) {
    Eigen::Vector2d sum = Eigen::Vector2d::Zero();
    int used = 0;
    for (size_t i = 0; i < n; ++i) {
      for (size_t j = 0; j < n; ++j) {
        const Eigen::Vector2d step = holes[j].centroid - holes[i].centroid;
        const double length = step.norm();
        if (i == j || length < 0.7 * pitch_px || length > 1.4 * pitch_px) continue;
        if (step.normalized().dot(axis.normalized()) < std::cos(40.0 * 3.14159265358979 / 180.0)) continue;
        sum += step;
        ++used;
      }
    }
    if (used == 0) throw std::runtime_error("hole grid: no neighbour step along a configured axis direction");
    return Eigen::Vector2d(sum / used);
  };
  result.step_x_px = mean_step(options.x_axis_in_image);
  result.step_y_px = mean_step(options.y_axis_in_image);
  Eigen::Matrix2d basis;
  basis << result.step_x_px, result.step_y_px;
  const Eigen::Matrix2d to_grid = basis.inverse();

  // Ids by unit steps from the anchor.
  const Eigen::Vector2d anchor = options.anchor_pixel.x() >= 0.0
                                     ? options.anchor_pixel
                                     : Eigen::Vector2d(0.5 * (image.width_px - 1), 0.5 * (image.height_px - 1));
  size_t start = 0;
  for (size_t i = 1; i < n; ++i) {
    if ((holes[i].centroid - anchor).norm() < (holes[start].centroid - anchor).norm()) start = i;
  }
  std::vector<int> column(n, 0), row(n, 0);
  std::vector<bool> assigned(n, false);
  std::deque<size_t> queue{start};
  assigned[start] = true;
  column[start] = options.anchor_column;
  row[start] = options.anchor_row;
  while (!queue.empty()) {
    const size_t i = queue.front();
    queue.pop_front();
    for (size_t j = 0; j < n; ++j) {
      if (assigned[j]) continue;
      const Eigen::Vector2d offset = to_grid * (holes[j].centroid - holes[i].centroid);
      const double a = std::round(offset.x()), b = std::round(offset.y());
      if (std::abs(a) + std::abs(b) < 1.0 || std::abs(a) > 1.0 || std::abs(b) > 1.0) continue;
      if (std::abs(offset.x() - a) > 0.25 || std::abs(offset.y() - b) > 0.25) continue;
      assigned[j] = true;
      column[j] = column[i] + static_cast<int>(a);
      row[j] = row[i] + static_cast<int>(b);
      queue.push_back(j);
    }
  }
  std::map<std::pair<int, int>, int> uses;
  for (size_t i = 0; i < n; ++i) {
    if (assigned[i]) ++uses[{row[i], column[i]}];
  }
  for (size_t i = 0; i < n; ++i) {
    if (!assigned[i] || uses[{row[i], column[i]}] > 1) {
      ++result.unassigned;
      continue;
    }
    result.holes.push_back({column[i], row[i], holes[i].centroid, holes[i].area});
  }
  std::sort(result.holes.begin(), result.holes.end(), [](const DetectedHole& a, const DetectedHole& b) {
    return a.row != b.row ? a.row < b.row : a.column < b.column;
  });
  return result;
}

}  // namespace scancell::optics
