#pragma once
// Synthetic scanner-calibration data from a known scanner: hole centres of the block (the paper's 4 mm
// grid) at several stage positions, and laser stripe points where the laser plane cuts the block, both
// projected with the true camera model and given Gaussian pixel noise. Ground truth for the tests.

#include <random>
#include <vector>

#include "calib/scanner_calibration.h"
#include "optics/reference_scanner.h"

namespace scancell::calib::testing {

struct SyntheticScannerSpec {
  std::vector<double> stage_positions_mm = {-12, -8, -4, 0, 4, 8, 12};  // the whole 24 mm depth of field
  int first_column = -7, last_column = 7;
  int first_row = -6, last_row = 6;
  double pitch_mm = 4.0;
  double hole_noise_px = 0.05;
  double stripe_noise_px = 0.2;  // along the row (the extraction's coordinate)
  int stripe_samples = 300;      // per laser image, over the block's height
  Eigen::Vector3d stage_direction = Eigen::Vector3d(0.004, -0.003, 1.0).normalized();
  double border_px = 8.0;  // holes closer to the image border are not detected
  unsigned seed = 1;
};

inline bool inside(const Eigen::Vector2d& pixel, const optics::ImageSize& size, double border) {
  return pixel.x() >= border && pixel.y() >= border && pixel.x() <= size.width_px - 1 - border &&
         pixel.y() <= size.height_px - 1 - border;
}

inline void make_views(const optics::CameraModel& camera, const optics::LaserPlane& plane,
                       const SyntheticScannerSpec& spec, std::vector<TargetView>& targets,
                       std::vector<LaserView>& lasers) {
  std::mt19937 random(spec.seed);
  std::normal_distribution<double> hole_noise(0.0, spec.hole_noise_px), stripe_noise(0.0, spec.stripe_noise_px);
  const auto size = camera.image_size();
  for (double stage : spec.stage_positions_mm) {
    TargetView target;
    target.stage_position_mm = stage;
    for (int column = spec.first_column; column <= spec.last_column; ++column) {
      for (int row = spec.first_row; row <= spec.last_row; ++row) {
        HoleObservation hole{column, row, Eigen::Vector2d::Zero()};
        const auto pixel = camera.project(hole_position_mm(hole, stage, spec.pitch_mm, spec.stage_direction));
        if (!pixel || !inside(*pixel, size, spec.border_px)) continue;
        hole.pixel = *pixel + Eigen::Vector2d(hole_noise(random), hole_noise(random));
        target.holes.push_back(hole);
      }
    }
    targets.push_back(target);

    // The laser line on the block: Z = stage · d_z and a X + b Y + c Z + d = 0.
    LaserView laser;
    laser.stage_position_mm = stage;
    const double z = stage * spec.stage_direction.z();
    for (int i = 0; i < spec.stripe_samples; ++i) {
      const double y = -22.0 + 44.0 * i / (spec.stripe_samples - 1);
      const Eigen::Vector3d point(-(plane.normal.y() * y + plane.normal.z() * z + plane.offset_mm) / plane.normal.x(),
                                  y, z);
      const auto pixel = camera.project(point);
      if (!pixel || !inside(*pixel, size, spec.border_px)) continue;
      laser.stripe_pixels.push_back(*pixel + Eigen::Vector2d(stripe_noise(random), 0.0));
    }
    lasers.push_back(laser);
  }
}

}  // namespace scancell::calib::testing
