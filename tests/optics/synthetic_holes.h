#pragma once
// Synthetic images of the hole-grid block, rendered through a camera model: each pixel's coverage by the
// holes from 4x4 rays per pixel cast onto the block's plane at its stage position (so perspective and
// distortion shape the holes exactly), dark holes on a bright face, Gaussian noise.

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "optics/camera_model.h"

namespace scancell::optics::testing {

struct HoleImageSpec {
  double stage_position_mm = 0.0;
  Eigen::Vector3d stage_direction = Eigen::Vector3d::UnitZ();
  double pitch_mm = 4.0;
  double hole_radius_mm = 1.0;
  int first_column = -9, last_column = 9, first_row = -8, last_row = 8;
  double face = 190.0, hole = 25.0, noise_sigma = 2.0;
};

inline std::vector<std::uint8_t> render_holes(const CameraModel& camera, const HoleImageSpec& spec,
                                              std::mt19937& random) {
  const int width = camera.image_size().width_px, height = camera.image_size().height_px;
  std::vector<double> coverage(static_cast<size_t>(width) * height, 0.0);
  const Eigen::Vector3d shift = spec.stage_position_mm * spec.stage_direction;
  for (int column = spec.first_column; column <= spec.last_column; ++column) {
    for (int row = spec.first_row; row <= spec.last_row; ++row) {
      const Eigen::Vector3d centre = Eigen::Vector3d(column * spec.pitch_mm, row * spec.pitch_mm, 0.0) + shift;
      const auto pixel = camera.project(centre);
      const auto edge = camera.project(centre + Eigen::Vector3d(spec.hole_radius_mm, 0, 0));
      if (!pixel || !edge) continue;
      const int reach = static_cast<int>((*edge - *pixel).norm() * 1.3) + 3;
      for (int v = std::max(0, int(pixel->y()) - reach); v <= std::min(height - 1, int(pixel->y()) + reach); ++v) {
        for (int u = std::max(0, int(pixel->x()) - reach); u <= std::min(width - 1, int(pixel->x()) + reach); ++u) {
          // Sub-pixel rays through the distortion linearised at the pixel centre (its curvature over a
          // pixel is ~1e-9 px), so only one iterative undistortion per pixel.
          const Eigen::Vector2d observed(u, v);
          const Eigen::Vector2d ideal = camera.undistort_pixel(observed);
          Eigen::Matrix2d jacobian;
          jacobian.col(0) = (camera.distort_pixel(ideal + Eigen::Vector2d(1e-3, 0)) -
                             camera.distort_pixel(ideal - Eigen::Vector2d(1e-3, 0))) /
                            2e-3;
          jacobian.col(1) = (camera.distort_pixel(ideal + Eigen::Vector2d(0, 1e-3)) -
                             camera.distort_pixel(ideal - Eigen::Vector2d(0, 1e-3))) /
                            2e-3;
          const Eigen::Matrix2d inverse = jacobian.inverse();
          int inside = 0;
          for (int sv = 0; sv < 4; ++sv) {
            for (int su = 0; su < 4; ++su) {
              const Ray3 ray = camera.ray_from_ideal_pixel(
                  ideal + inverse * Eigen::Vector2d(-0.375 + 0.25 * su, -0.375 + 0.25 * sv));
              const double t = (shift.z() - ray.origin_mm.z()) / ray.direction.z();
              const Eigen::Vector3d on_block = ray.point_at(t) - centre;
              if (on_block.head<2>().norm() < spec.hole_radius_mm) ++inside;
            }
          }
          coverage[static_cast<size_t>(v) * width + u] += inside / 16.0;
        }
      }
    }
  }
  std::normal_distribution<double> noise(0.0, spec.noise_sigma);
  std::vector<std::uint8_t> image(coverage.size());
  for (size_t i = 0; i < image.size(); ++i) {
    const double value = spec.face + (spec.hole - spec.face) * std::min(1.0, coverage[i]) + noise(random);
    image[i] = static_cast<std::uint8_t>(std::clamp(std::round(value), 0.0, 255.0));
  }
  return image;
}

}  // namespace scancell::optics::testing
