#include "optics/chessboard_detector.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace scancell::optics {

void ChessboardOptions::Check() const {
  if (inner_columns < 2 || inner_rows < 2 || refine_window_px < 1) {
    throw std::invalid_argument("chessboard options: at least 2x2 inner corners and a refine window >= 1 px");
  }
}

std::optional<std::vector<Eigen::Vector2d>> detect_chessboard(const ImageView& image,
                                                              const ChessboardOptions& options) {
  image.Check();
  options.Check();
  cv::Mat gray;
  if (image.format == PixelFormat::kMono8) {
    gray = cv::Mat(image.height_px, image.width_px, CV_8UC1, const_cast<std::uint8_t*>(image.data),
                   static_cast<size_t>(image.stride_bytes));
  } else {
    cv::Mat(image.height_px, image.width_px, CV_16UC1, const_cast<std::uint8_t*>(image.data),
            static_cast<size_t>(image.stride_bytes))
        .convertTo(gray, CV_8U, 1.0 / 256.0);
  }
  const cv::Size pattern(options.inner_columns, options.inner_rows);
  std::vector<cv::Point2f> corners;
  if (!cv::findChessboardCorners(gray, pattern, corners, cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
    return std::nullopt;
  }
  cv::cornerSubPix(gray, corners, cv::Size(options.refine_window_px, options.refine_window_px), cv::Size(-1, -1),
                   cv::TermCriteria(cv::TermCriteria::EPS | cv::TermCriteria::COUNT, 100, 1e-4));
  std::vector<Eigen::Vector2d> result;
  result.reserve(corners.size());
  for (const auto& corner : corners) result.emplace_back(corner.x, corner.y);
  return result;
}

}  // namespace scancell::optics
