#include "optics/chessboard_detector.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "geometry/rigid_transform.h"
#include "optics/reference_scanner.h"

namespace scancell::optics {
namespace {

// A 10 x 7 square board (9 x 6 inner corners, 4 mm) tilted 15° before the reference camera without
// distortion, rendered with 4 x 4 rays per pixel (closed-form rays, so the test stays fast).
TEST(ChessboardDetector, FindsTheInnerCornersToSubPixel) {
  const OpenCvCameraModel camera(reference_intrinsics(), {}, reference_camera_from_scanner(), reference_image_size());
  const Eigen::Matrix3d rotation(Eigen::AngleAxisd(geometry::radians_from_degrees(15.0), Eigen::Vector3d::UnitY()));
  const Eigen::Isometry3d scanner_from_board =
      geometry::make_isometry(rotation, -(rotation * Eigen::Vector3d(16, 10, 0)));
  const Eigen::Isometry3d board_from_scanner = scanner_from_board.inverse();
  std::vector<std::uint8_t> image(1280 * 1024);
  std::mt19937 random(71);
  std::normal_distribution<double> noise(0.0, 2.0);
  for (int v = 0; v < 1024; ++v) {
    for (int u = 0; u < 1280; ++u) {
      double white = 0.0;
      for (int s = 0; s < 16; ++s) {
        const Ray3 ray = camera.ray_from_ideal_pixel({u - 0.375 + 0.25 * (s % 4), v - 0.375 + 0.25 * (s / 4)});
        const Eigen::Vector3d origin = board_from_scanner * ray.origin_mm;
        const Eigen::Vector3d direction = board_from_scanner.linear() * ray.direction;
        const Eigen::Vector3d hit = origin - origin.z() / direction.z() * direction;
        // Squares from (-4, -4) to (36, 24): 10 x 7, a white margin around.
        const int i = static_cast<int>(std::floor((hit.x() + 4.0) / 4.0)),
                  j = static_cast<int>(std::floor((hit.y() + 4.0) / 4.0));
        const bool on_board = i >= 0 && i < 10 && j >= 0 && j < 7;
        white += (!on_board || (i + j) % 2 == 1) ? 1.0 : 0.0;
      }
      image[v * 1280 + u] =
          static_cast<std::uint8_t>(std::clamp(std::round(30.0 + 180.0 * white / 16.0 + noise(random)), 0.0, 255.0));
    }
  }
  const ImageView view{image.data(), 1280, 1024, 1280, PixelFormat::kMono8};
  const auto corners = detect_chessboard(view, ChessboardOptions{});
  ASSERT_TRUE(corners.has_value());
  ASSERT_EQ(corners->size(), 54u);
  // OpenCV may number the board from either end; match each truth corner to its nearest detection.
  double sum_squares = 0.0;
  for (int r = 0; r < 6; ++r) {
    for (int c = 0; c < 9; ++c) {
      const Eigen::Vector2d truth = *camera.project(scanner_from_board * Eigen::Vector3d(c * 4.0, r * 4.0, 0.0));
      double nearest = 1e9;
      for (const auto& corner : *corners) nearest = std::min(nearest, (corner - truth).norm());
      sum_squares += nearest * nearest;
    }
  }
  const double rms = std::sqrt(sum_squares / 54);
  std::printf("chessboard corners: RMS %.3f px against truth\n", rms);
  EXPECT_LT(rms, 0.2);  // OpenCV's cornerSubPix at 2 DN noise on a 15° tilted board (~0.12 px here)
  std::vector<std::uint8_t> blank(1280 * 1024, 128);
  EXPECT_FALSE(detect_chessboard(ImageView{blank.data(), 1280, 1024, 1280, PixelFormat::kMono8}, ChessboardOptions{})
                   .has_value());
}

}  // namespace
}  // namespace scancell::optics
