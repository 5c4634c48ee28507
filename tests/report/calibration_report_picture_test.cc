#include "report/calibration_report_picture.h"

#include <gtest/gtest.h>

#include <random>

#include "picture_checks.h"
#include "support/temp_directory.h"

namespace scancell::report {
namespace {

using namespace picture_checks;

const cv::Vec3b kHistogramBlue(190, 120, 40), kPoseOrange(40, 140, 230), kSigmaGreen(90, 170, 60);

CalibrationReportData example_report() {
  std::mt19937 random(8);
  std::normal_distribution<double> noise(0.0, 0.02);
  CalibrationReportData data;
  data.title = "TCP calibration, job 12";
  data.summary_lines = {"RMS residual 0.021 mm over 4000 points, 40 poses"};
  data.image_width_px = 1280;
  data.image_height_px = 1024;
  for (int pose = 0; pose < 40; ++pose) {
    double sum = 0.0;
    for (int k = 0; k < 100; ++k) {
      const double r = noise(random) * (1.0 + pose / 40.0);
      data.residuals.push_back(r);
      sum += r * r;
      // Stripe points down a column at u = 640, residuals growing to the bottom of the image.
      data.image_residuals.push_back({640.0, 10.0 * k, r});
    }
    data.per_pose.push_back({std::to_string(pose + 1), std::sqrt(sum / 100)});
  }
  data.parameters = {{"tx", 12.3, 0.05, "mm"},
                     {"ty", -4.0, 0.02, "mm"},
                     {"rx", 0.5, 0.01, "deg"},
                     {"sphere r", 12.7, std::numeric_limits<double>::quiet_NaN(), "mm"}};
  return data;
}

TEST(CalibrationReportPicture, IsAValidPngWithEveryPanelDrawn) {
  const Picture picture = render_calibration_report(example_report());
  const cv::Mat image = decode(picture);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 1280);
  EXPECT_EQ(image.rows, 960);
  EXPECT_GT(distinct_colours(image), 50u);
  // The histogram's bars are in the histogram panel, and only there.
  EXPECT_GT(count_colour(region(image, picture.panel("histogram")), kHistogramBlue), 2000);
  EXPECT_EQ(count_colour(region(image, picture.panel("per pose")), kHistogramBlue), 0);
  // One orange bar per pose.
  EXPECT_GT(count_colour(region(image, picture.panel("per pose")), kPoseOrange), 40 * 20);
  // Three sigma bars (the fourth parameter has none), drawn in the parameter panel.
  EXPECT_GT(count_colour(region(image, picture.panel("parameters")), kSigmaGreen), 3 * 50);
}

TEST(CalibrationReportPicture, ResidualMapPutsEachResidualWhereItWasSeen) {
  CalibrationReportData data = example_report();
  const Picture picture = render_calibration_report(data);
  const cv::Mat map = region(decode(picture), picture.panel("image residuals"));
  // The residuals lie on the image's middle column: coloured pixels there, none at a quarter of the width.
  const PicturePanel& panel = picture.panel("image residuals");
  const double scale = std::min(double(panel.width_px - 110) / 1280, double(panel.height_px - 30) / 1024);
  const int middle = 10 + static_cast<int>(640 * scale), quarter = 10 + static_cast<int>(320 * scale);
  int coloured_middle = 0, coloured_quarter = 0;
  for (int y = 10; y < 10 + static_cast<int>(1000 * scale); ++y) {
    const cv::Vec3b m = map.at<cv::Vec3b>(y, middle), q = map.at<cv::Vec3b>(y, quarter);
    coloured_middle += std::max({m[0], m[1], m[2]}) - std::min({m[0], m[1], m[2]}) > 40;
    coloured_quarter += std::max({q[0], q[1], q[2]}) - std::min({q[0], q[1], q[2]}) > 40;
  }
  EXPECT_GT(coloured_middle, static_cast<int>(0.9 * 1000 * scale));
  EXPECT_EQ(coloured_quarter, 0);
}

TEST(CalibrationReportPicture, EmptyPanelsSayWhyAndTheRestIsStillDrawn) {
  CalibrationReportData data = example_report();
  data.image_residuals.clear();
  const Picture picture = render_calibration_report(data);
  const cv::Mat image = decode(picture);
  // The note is grey text; the panel has no colour map pixels.
  const cv::Mat map = region(image, picture.panel("image residuals"));
  EXPECT_GT(count_colour(map, {120, 120, 120}, 30), 50);
  EXPECT_GT(count_colour(region(image, picture.panel("histogram")), kHistogramBlue), 2000);
}

TEST(CalibrationReportPicture, RefusesNonFiniteResiduals) {
  CalibrationReportData data = example_report();
  data.residuals.push_back(std::numeric_limits<double>::infinity());
  EXPECT_THROW(render_calibration_report(data), std::invalid_argument);
}

TEST(CalibrationReportPicture, WritesTheFileAtomically) {
  scancell::testing::TempDirectory directory;
  const auto path = directory.path() / "report.png";
  write_picture(path, render_calibration_report(example_report()));
  const cv::Mat read = cv::imread(path.string(), cv::IMREAD_COLOR);
  EXPECT_EQ(read.cols, 1280);
  EXPECT_FALSE(std::filesystem::exists(directory.path() / "report.png.tmp"));
  EXPECT_THROW(write_picture(directory.path() / "missing" / "x.png", render_calibration_report(example_report())),
               std::runtime_error);
}

}  // namespace
}  // namespace scancell::report
