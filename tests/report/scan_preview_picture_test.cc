#include "report/scan_preview_picture.h"

#include <gtest/gtest.h>

#include <random>

#include "picture_checks.h"

namespace scancell::report {
namespace {

using namespace picture_checks;
using geometry::Vector3;

// The upper half of a sphere of radius 40 mm at (100, 50, 20), with seeded noise along the normal: the
// distance to the true surface is known per point.
ScanPreviewData sphere_cap(std::size_t count) {
  std::mt19937 random(81);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.03);
  ScanPreviewData data;
  data.title = "scan, job 14";
  const Vector3 centre(100, 50, 20);
  while (data.points_mm.size() < count) {
    Vector3 d(unit(random), unit(random), unit(random));
    if (d.norm() > 1.0 || d.norm() < 1e-3 || d.z() < 0.0) continue;
    d.normalize();
    const double e = noise(random);
    data.points_mm.push_back(centre + (40.0 + e) * d);
    data.distance_to_truth_mm.push_back(e);
  }
  return data;
}

bool is_white(const cv::Vec3b& c) { return c[0] == 255 && c[1] == 255 && c[2] == 255; }

TEST(ScanPreviewPicture, ThreeViewsOfTheCloudInAValidPng) {
  const ScanPreviewData data = sphere_cap(60000);
  const Picture picture = render_scan_preview(data);
  const cv::Mat image = decode(picture);
  ASSERT_FALSE(image.empty());
  EXPECT_GT(distinct_colours(image), 100u);
  for (const char* view : {"top view", "front view", "side view"}) {
    const PicturePanel& panel = picture.panel(view);
    const cv::Mat region_of_view = region(image, panel);
    // The cap fills the middle of every view; the corners stay white.
    EXPECT_FALSE(is_white(region_of_view.at<cv::Vec3b>(panel.height_px / 2, panel.width_px / 2))) << view;
    EXPECT_TRUE(is_white(region_of_view.at<cv::Vec3b>(3, 3))) << view;
    EXPECT_GT(count_not_white(region_of_view), panel.width_px * panel.height_px / 6) << view;
  }
  // The top view of a sphere cap is a disc: its width equals its height (within a few pixels).
  const cv::Mat top = region(image, picture.panel("top view"));
  int left = top.cols, right = 0, first = top.rows, last = 0;
  for (int y = 2; y < top.rows - 26; ++y) {
    for (int x = 2; x < top.cols - 2; ++x) {
      if (is_white(top.at<cv::Vec3b>(y, x))) continue;
      left = std::min(left, x), right = std::max(right, x), first = std::min(first, y), last = std::max(last, y);
    }
  }
  EXPECT_NEAR(right - left, last - first, 6);
}

TEST(ScanPreviewPicture, ColourByTruthDiffersFromColourByHeight) {
  ScanPreviewData data = sphere_cap(20000);
  const cv::Mat by_truth = decode(render_scan_preview(data));
  data.distance_to_truth_mm.clear();
  const Picture height_picture = render_scan_preview(data);
  const cv::Mat by_height = decode(height_picture);
  const cv::Mat top_truth = region(by_truth, height_picture.panel("top view"));
  const cv::Mat top_height = region(by_height, height_picture.panel("top view"));
  // By height, the cap's top (middle of the top view) and its rim differ in colour; by distance to the true
  // surface, the colour is noise and does not follow the height.
  const PicturePanel& panel = height_picture.panel("top view");
  // The reddest pixel near the middle (splat edges are shaded darker).
  cv::Vec3b centre(255, 255, 255);
  for (int dy = -4; dy <= 4; ++dy) {
    for (int dx = -4; dx <= 4; ++dx) {
      const cv::Vec3b c = top_height.at<cv::Vec3b>(panel.height_px / 2 - 13 + dy, panel.width_px / 2 + dx);
      if (c != cv::Vec3b(255, 255, 255) && (centre == cv::Vec3b(255, 255, 255) || c[2] > centre[2])) centre = c;
    }
  }
  EXPECT_GT(cv::norm(cv::Mat(top_truth != top_height), cv::NORM_L1), 0.0);
  const cv::Mat bar = region(by_height, height_picture.panel("colour bar"));
  // The top of the cap is the highest: its colour is the top of the colour bar's (red end of Turbo).
  EXPECT_GT(centre[2], 100);  // Turbo's top end is a dark red, (R, G, B) ≈ (122, 4, 3)
  EXPECT_LT(centre[0], 60);
  EXPECT_LT(centre[1], 60);
  EXPECT_GT(bar.at<cv::Vec3b>(2, bar.cols / 2)[2], 100);
}

TEST(ScanPreviewPicture, EmptyCloudStillGivesAPictureAndBadDistancesAreRefused) {
  ScanPreviewData empty;
  empty.title = "empty";
  const Picture picture = render_scan_preview(empty);
  EXPECT_FALSE(decode(picture).empty());
  ScanPreviewData bad = sphere_cap(100);
  bad.distance_to_truth_mm.pop_back();
  EXPECT_THROW(render_scan_preview(bad), std::invalid_argument);
}

TEST(ScanPreviewPicture, ThinsLargeCloudsToTheLimit) {
  ScanPreviewData data = sphere_cap(30000);
  data.max_points = 1000;
  const Picture thin = render_scan_preview(data);
  const cv::Mat image = decode(thin);
  const PicturePanel& panel = thin.panel("top view");
  // 1000 splats of at most 7x7 pixels (inside the frame, above the scale bar), fewer than 30000 would make.
  const cv::Mat inside = region(image, panel)(cv::Rect(2, 2, panel.width_px - 4, panel.height_px - 30));
  EXPECT_LE(count_not_white(inside), 1000 * 49);
  EXPECT_GT(count_not_white(inside), 1000);
  data.max_points = 400000;
  const Picture full = render_scan_preview(data);
  EXPECT_GT(count_not_white(region(decode(full), panel)(cv::Rect(2, 2, panel.width_px - 4, panel.height_px - 30))),
            count_not_white(inside));
}

}  // namespace
}  // namespace scancell::report
