#include "report/stripe_overlay_picture.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "picture_checks.h"

namespace scancell::report {
namespace {

using namespace picture_checks;

// A 320x240 Mono8 frame with a vertical Gaussian stripe along u = 100 + 0.2·v, seeded noise, and on rows
// 200..209 a second equal peak at u = 250 (the extractor rejects those rows as double peaks).
struct SyntheticFrame {
  int width = 320, height = 240;
  std::vector<std::uint8_t> pixels;
  optics::ImageView view() const {
    optics::ImageView v;
    v.data = pixels.data();
    v.width_px = width;
    v.height_px = height;
    v.stride_bytes = width;
    return v;
  }
};

SyntheticFrame stripe_frame() {
  SyntheticFrame frame;
  frame.pixels.resize(static_cast<std::size_t>(frame.width) * frame.height);
  std::mt19937 random(3);
  std::normal_distribution<double> noise(0.0, 1.5);
  for (int v = 0; v < frame.height; ++v) {
    const double centre = 100.0 + 0.2 * v;
    for (int u = 0; u < frame.width; ++u) {
      double value = 12.0 + 180.0 * std::exp(-0.5 * std::pow((u - centre) / 1.6, 2)) + noise(random);
      if (v >= 200 && v < 210) value += 180.0 * std::exp(-0.5 * std::pow((u - 250.0) / 1.6, 2));
      frame.pixels[static_cast<std::size_t>(v) * frame.width + u] =
          static_cast<std::uint8_t>(std::clamp(value, 0.0, 255.0));
    }
  }
  return frame;
}

TEST(StripeOverlayPicture, DrawsTheDetectedStripeOnTheFrame) {
  const SyntheticFrame frame = stripe_frame();
  StripeOverlayData data;
  data.title = "job 3, frame 17";
  data.image = frame.view();
  optics::StripeExtractor extractor({});
  extractor.extract(data.image, data.stripe);
  const Picture picture = render_stripe_overlay(data);
  const cv::Mat image = decode(picture);
  ASSERT_FALSE(image.empty());
  EXPECT_GT(distinct_colours(image), 20u);
  const cv::Mat drawn = region(image, picture.panel("frame"));
  ASSERT_EQ(drawn.cols, 320);
  ASSERT_EQ(drawn.rows, 240);
  int green_on_stripe = 0, valid = 0;
  for (const auto& point : data.stripe) {
    if (!point.valid) continue;
    ++valid;
    const cv::Vec3b c =
        drawn.at<cv::Vec3b>(static_cast<int>(std::lround(point.v_px)), static_cast<int>(std::lround(point.u_px)));
    green_on_stripe += c == cv::Vec3b(0, 255, 0);
    // Where the extractor found it is where the stripe was made.
    EXPECT_NEAR(point.u_px, 100.0 + 0.2 * point.v_px, 0.3);
  }
  EXPECT_GE(valid, 220);
  EXPECT_EQ(green_on_stripe, valid);
  // Away from the stripe the frame is grey, as it was.
  const cv::Vec3b background = drawn.at<cv::Vec3b>(50, 20);
  EXPECT_EQ(background[0], background[1]);
  EXPECT_EQ(background[1], background[2]);
  EXPECT_EQ(background[0], frame.pixels[50 * 320 + 20]);
  // The double-peak rows carry red ticks, the others none.
  const cv::Mat ticks = region(image, picture.panel("rejected"));
  EXPECT_EQ(ticks.at<cv::Vec3b>(205, 2), cv::Vec3b(0, 0, 255));
  EXPECT_EQ(ticks.at<cv::Vec3b>(50, 2), cv::Vec3b(255, 255, 255));
}

TEST(StripeOverlayPicture, Mono16IsScaledForDisplayAndABadViewIsRefused) {
  std::vector<std::uint16_t> pixels(64 * 48, 100 * 256);
  StripeOverlayData data;
  data.image.data = reinterpret_cast<const std::uint8_t*>(pixels.data());
  data.image.width_px = 64;
  data.image.height_px = 48;
  data.image.stride_bytes = 64 * 2;
  data.image.format = optics::PixelFormat::kMono16;
  const Picture picture = render_stripe_overlay(data);
  const cv::Mat drawn = region(decode(picture), picture.panel("frame"));
  EXPECT_EQ(drawn.at<cv::Vec3b>(10, 10), cv::Vec3b(100, 100, 100));
  // 12-bit data in the low bits (100 DN of 8 bits = 1600) shows as 100 too: the depth is detected, not
  // taken as 16 bits (1600 / 256 = 6, nearly black), unless detection is off.
  std::vector<std::uint16_t> twelve_bits(64 * 48, 100 * 16);
  twelve_bits[5] = 4095;
  data.image.data = reinterpret_cast<const std::uint8_t*>(twelve_bits.data());
  const Picture low_bits = render_stripe_overlay(data);
  EXPECT_EQ(region(decode(low_bits), low_bits.panel("frame")).at<cv::Vec3b>(10, 10), cv::Vec3b(100, 100, 100));
  data.detect_mono16_depth = false;
  const Picture as_given = render_stripe_overlay(data);
  EXPECT_EQ(region(decode(as_given), as_given.panel("frame")).at<cv::Vec3b>(10, 10), cv::Vec3b(6, 6, 6));
  data.image.data = nullptr;
  EXPECT_THROW(render_stripe_overlay(data), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::report
