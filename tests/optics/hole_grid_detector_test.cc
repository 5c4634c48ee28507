#include "optics/hole_grid_detector.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "optics/reference_scanner.h"
#include "synthetic_holes.h"

namespace scancell::optics {
namespace {

// The reference scanner sees the block's +X to the left and +Y downwards (R_w ≈ a half turn about Y).
HoleGridDetectorOptions reference_options() {
  HoleGridDetectorOptions options;
  options.x_axis_in_image = Eigen::Vector2d(-1.0, 0.0);
  options.y_axis_in_image = Eigen::Vector2d(0.0, 1.0);
  return options;
}

TEST(HoleGridDetector, FindsEveryWholeHoleWithItsIdAndSubPixelCentre) {
  const DltCameraModel camera = reference_dlt_camera();
  std::mt19937 random(41);
  for (double stage_mm : {-12.0, 0.0, 12.0}) {
    testing::HoleImageSpec spec;
    spec.stage_position_mm = stage_mm;
    const auto image = testing::render_holes(camera, spec, random);
    const ImageView view{image.data(), 1280, 1024, 1280, PixelFormat::kMono8};
    const HoleGridDetection detection = detect_hole_grid(view, reference_options());
    int expected = 0;
    double sum_squares = 0.0;
    for (int column = spec.first_column; column <= spec.last_column; ++column) {
      for (int row = spec.first_row; row <= spec.last_row; ++row) {
        const Eigen::Vector3d centre(column * 4.0, row * 4.0, stage_mm);
        const auto pixel = camera.project(centre);
        // Holes whole inside the image, with a margin for their radius (~25–28 px).
        if (pixel->x() < 32 || pixel->y() < 32 || pixel->x() > 1247 || pixel->y() > 991) continue;
        ++expected;
        const auto found = std::find_if(detection.holes.begin(), detection.holes.end(), [&](const DetectedHole& hole) {
          return hole.column == column && hole.row == row;
        });
        ASSERT_NE(found, detection.holes.end()) << "hole " << column << "," << row << " at stage " << stage_mm;
        sum_squares += (found->centroid_px - *pixel).squaredNorm();
      }
    }
    const double rms = std::sqrt(sum_squares / expected);
    std::printf("stage %+.0f mm: %zu holes (%d expected whole), %d cut by the border, centroid RMS %.4f px\n", stage_mm,
                detection.holes.size(), expected, detection.rejected_border, rms);
    EXPECT_GT(detection.rejected_border, 0);  // the grid overflows the image: some holes are cut
    EXPECT_EQ(detection.unassigned, 0);
    EXPECT_LT(rms, 0.05);
    EXPECT_GE(static_cast<int>(detection.holes.size()), expected);
  }
}

TEST(HoleGridDetector, AnchorIdIsApplied) {
  const DltCameraModel camera = reference_dlt_camera();
  std::mt19937 random(42);
  testing::HoleImageSpec spec;
  const auto image = testing::render_holes(camera, spec, random);
  const ImageView view{image.data(), 1280, 1024, 1280, PixelFormat::kMono8};
  HoleGridDetectorOptions options = reference_options();
  options.anchor_column = 10;
  options.anchor_row = 20;
  const auto detection = detect_hole_grid(view, options);
  const auto centre = std::find_if(detection.holes.begin(), detection.holes.end(),
                                   [](const DetectedHole& hole) { return hole.column == 10 && hole.row == 20; });
  ASSERT_NE(centre, detection.holes.end());
  EXPECT_LT((centre->centroid_px - *camera.project({0, 0, 0})).norm(), 0.1);
}

TEST(HoleGridDetector, BlankImageIsAnError) {
  std::vector<std::uint8_t> image(640 * 480, 128);
  const ImageView view{image.data(), 640, 480, 640, PixelFormat::kMono8};
  EXPECT_THROW(detect_hole_grid(view), std::runtime_error);
  HoleGridDetectorOptions options;
  options.y_axis_in_image = options.x_axis_in_image;
  EXPECT_THROW(detect_hole_grid(view, options), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::optics
