#include "scan/profile_pipeline.h"

#include <gtest/gtest.h>

#include <cmath>
#include <mutex>

#include "optics/reference_scanner.h"

namespace scancell::scan {
namespace {

// A frame whose stripe runs down the image at column `u_px` (a Gaussian across it), so that every row
// triangulates to the laser plane at one depth.
PipelineFrame stripe_frame(int width, int height, double u_px, double time_s) {
  PipelineFrame frame;
  frame.width_px = width;
  frame.height_px = height;
  frame.pixels.assign(static_cast<std::size_t>(width) * height, 0);
  for (int v = 0; v < height; ++v) {
    for (int u = std::max(0, static_cast<int>(u_px) - 6); u < std::min(width, static_cast<int>(u_px) + 7); ++u) {
      const double x = (u - u_px) / 1.5;
      frame.pixels[static_cast<std::size_t>(v) * width + u] = static_cast<std::uint8_t>(200.0 * std::exp(-0.5 * x * x));
    }
  }
  frame.mid_exposure_time_s = time_s;
  return frame;
}

struct Collected {
  std::mutex mutex;
  std::vector<ProcessedProfile> profiles;
};

TEST(ProfilePipeline, PointsBeyondTheDepthOfFieldAreLeftOutAndCounted) {
  const auto camera = optics::reference_opencv_camera();
  const auto plane = optics::reference_laser_plane();
  const MeasuringField field = measuring_field(camera, plane, 24.0);
  // The columns where the field's centre and a point 20 mm beyond its depth of field image (centre row).
  const auto inside = camera.project(field.center_mm);
  const auto outside = camera.project(field.center_mm + (0.5 * field.depth_of_field_mm + 20.0) * field.depth_direction);
  ASSERT_TRUE(inside && outside);
  ASSERT_GT(std::abs(inside->x() - outside->x()), 20.0) << "depth must move the stripe across the image";
  const int width = camera.image_size().width_px, height = camera.image_size().height_px;

  for (const bool with_field : {false, true}) {
    ProfilePipelineOptions options;
    if (with_field) options.field = field;
    Collected collected;
    ProfilePipeline pipeline(
        camera, plane, CellCalibration{}, options,
        [](double) { return std::optional<Isometry3>(Isometry3::Identity()); },
        [&collected](const ProcessedProfile& profile) {
          std::lock_guard lock(collected.mutex);
          collected.profiles.push_back(profile);
        });
    ASSERT_TRUE(pipeline.push(stripe_frame(width, height, inside->x(), 1.0)));
    ASSERT_TRUE(pipeline.push(stripe_frame(width, height, outside->x(), 2.0)));
    pipeline.finish();
    pipeline.rethrow_if_failed();
    ASSERT_EQ(collected.profiles.size(), 2u);
    std::size_t near_points = 0, far_points = 0;
    for (const auto& profile : collected.profiles) {
      (profile.mid_exposure_time_s < 1.5 ? near_points : far_points) += profile.points_out_mm.size();
      for (const Vector3& point : profile.points_out_mm) {
        EXPECT_NEAR(plane.signed_distance_mm(point), 0.0, 1e-6);  // scanner frame = output frame here
      }
    }
    EXPECT_GT(near_points, static_cast<std::size_t>(height / 2)) << "with_field " << with_field;
    if (with_field) {
      EXPECT_EQ(far_points, 0u);
      EXPECT_GT(pipeline.statistics().points_outside_field, static_cast<std::size_t>(height / 2));
    } else {
      EXPECT_GT(far_points, static_cast<std::size_t>(height / 2));
      EXPECT_EQ(pipeline.statistics().points_outside_field, 0u);
    }
  }
}

}  // namespace
}  // namespace scancell::scan
