#pragma once
// Shared checks of a rendered picture: it decodes as PNG to the size it claims, and what is in a panel.

#include <gtest/gtest.h>

#include <cstdlib>
#include <set>
#include <tuple>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "report/picture.h"

namespace scancell::report::picture_checks {

// Decodes the PNG bytes (fails the test when they are not a PNG of the stated size).
// With $SCANCELL_PICTURE_DIR set, the picture is also written there (named after the test), to look at.
inline cv::Mat decode(const Picture& picture) {
  if (const char* folder = std::getenv("SCANCELL_PICTURE_DIR")) {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    write_picture(std::filesystem::path(folder) / (std::string(info->test_suite_name()) + "." + info->name() + ".png"),
                  picture);
  }
  EXPECT_GE(picture.png.size(), 8u);
  static const unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  EXPECT_TRUE(std::equal(kSignature, kSignature + 8, picture.png.begin())) << "not a PNG signature";
  cv::Mat image = cv::imdecode(picture.png, cv::IMREAD_COLOR);
  EXPECT_FALSE(image.empty()) << "OpenCV cannot decode the PNG";
  if (!image.empty()) {
    EXPECT_EQ(image.cols, picture.width_px);
    EXPECT_EQ(image.rows, picture.height_px);
  }
  return image;
}

inline cv::Mat region(const cv::Mat& image, const PicturePanel& panel) {
  return image(cv::Rect(panel.x_px, panel.y_px, panel.width_px, panel.height_px));
}

inline std::size_t distinct_colours(const cv::Mat& image) {
  std::set<std::tuple<int, int, int>> colours;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const cv::Vec3b c = image.at<cv::Vec3b>(y, x);
      colours.insert({c[0], c[1], c[2]});
    }
  }
  return colours.size();
}

// Pixels within `tolerance` of a BGR colour.
inline int count_colour(const cv::Mat& image, const cv::Vec3b& bgr, int tolerance = 8) {
  int count = 0;
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const cv::Vec3b c = image.at<cv::Vec3b>(y, x);
      if (std::abs(c[0] - bgr[0]) <= tolerance && std::abs(c[1] - bgr[1]) <= tolerance &&
          std::abs(c[2] - bgr[2]) <= tolerance)
        ++count;
    }
  }
  return count;
}

inline int count_not_white(const cv::Mat& image) {
  return image.rows * image.cols - count_colour(image, {255, 255, 255}, 0);
}

}  // namespace scancell::report::picture_checks
