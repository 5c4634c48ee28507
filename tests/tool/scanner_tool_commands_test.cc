// scancell-tool's scanner subcommands end to end on rendered images: calibrate-scanner on target and laser
// images of the reference scanner, stripe on a laser image, triangulate its points; checked against truth.
#include <sys/wait.h>

#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "calib/scanner_calibration_file.h"
#include "optics/reference_scanner.h"
#include "optics/synthetic_holes.h"
#include "support/child_process.h"
#include "support/temp_directory.h"

namespace scancell {
namespace {

int run_tool(const std::vector<std::string>& arguments, const testing::TempDirectory& directory) {
  std::vector<std::string> argv = {std::string(SCANCELL_BINARY_DIR) + "/src/tool/scancell-tool"};
  argv.insert(argv.end(), arguments.begin(), arguments.end());
  testing::ChildProcess child(argv, (directory / "tool.log").string());
  const auto status = child.wait(std::chrono::seconds(120));
  if (!status || !WIFEXITED(*status)) return -1;
  return WEXITSTATUS(*status);
}

// The laser line on the block at a stage position, rendered per row: the line's sub-pixel crossing of each
// row (from a dense sampling of its projection), a pixel-integrated Gaussian cross-section (σ 2 px, peak
// 200 DN) over a black level of 6 DN, 2 DN noise. Returns the true crossing per row (NaN: none).
std::vector<double> render_laser(const optics::CameraModel& camera, const optics::LaserPlane& plane, double stage_mm,
                                 std::mt19937& random, cv::Mat& image) {
  std::vector<double> crossing(1024, std::nan(""));
  std::vector<Eigen::Vector2d> samples;
  for (double y = -30.0; y <= 30.0; y += 0.002) {
    const Eigen::Vector3d point(
        -(plane.normal.y() * y + plane.normal.z() * stage_mm + plane.offset_mm) / plane.normal.x(), y, stage_mm);
    samples.push_back(*camera.project(point));
  }
  for (size_t i = 1; i < samples.size(); ++i) {
    const auto& a = samples[i - 1];
    const auto& b = samples[i];
    for (int v = static_cast<int>(std::ceil(std::min(a.y(), b.y()))); v <= std::floor(std::max(a.y(), b.y())); ++v) {
      if (v < 0 || v >= 1024 || a.y() == b.y()) continue;
      crossing[v] = a.x() + (b.x() - a.x()) * (v - a.y()) / (b.y() - a.y());
    }
  }
  image = cv::Mat(1024, 1280, CV_8UC1);
  std::normal_distribution<double> noise(0.0, 2.0);
  const double sigma = 2.0, k = 1.0 / (sigma * std::sqrt(2.0));
  for (int v = 0; v < 1024; ++v) {
    for (int u = 0; u < 1280; ++u) {
      double value = 6.0;
      if (!std::isnan(crossing[v]) && std::abs(u - crossing[v]) < 20) {
        value += 200.0 * sigma * std::sqrt(3.14159265358979 / 2.0) *
                 (std::erf((u + 0.5 - crossing[v]) * k) - std::erf((u - 0.5 - crossing[v]) * k));
      }
      image.at<std::uint8_t>(v, u) =
          static_cast<std::uint8_t>(std::clamp(std::round(value + noise(random)), 0.0, 255.0));
    }
  }
  return crossing;
}

TEST(ScannerToolCommands, CalibrateScannerStripeAndTriangulate) {
  testing::TempDirectory directory;
  std::mt19937 random(51);
  const auto camera = optics::reference_dlt_camera();
  const auto plane = optics::reference_laser_plane();
  nlohmann::json images = nlohmann::json::array();
  cv::Mat laser_at_zero;
  std::vector<double> truth_at_zero;
  for (double stage_mm : {-12.0, -6.0, 0.0, 6.0, 12.0}) {
    optics::testing::HoleImageSpec spec;
    spec.stage_position_mm = stage_mm;
    const auto pixels = optics::testing::render_holes(camera, spec, random);
    const std::string target = "target_" + std::to_string(static_cast<int>(stage_mm)) + ".png";
    ASSERT_TRUE(cv::imwrite((directory / target).string(),
                            cv::Mat(1024, 1280, CV_8UC1, const_cast<std::uint8_t*>(pixels.data()))));
    cv::Mat laser;
    const auto truth = render_laser(camera, plane, stage_mm, random, laser);
    const std::string laser_file = "laser_" + std::to_string(static_cast<int>(stage_mm)) + ".png";
    ASSERT_TRUE(cv::imwrite((directory / laser_file).string(), laser));
    if (stage_mm == 0.0) {
      laser_at_zero = laser;
      truth_at_zero = truth;
    }
    images.push_back({{"file", target}, {"kind", "target"}, {"stage_position_mm", stage_mm}});
    images.push_back({{"file", laser_file}, {"kind", "laser"}, {"stage_position_mm", stage_mm}});
  }
  const nlohmann::json dataset = {{"images", images},
                                  {"hole_pitch_mm", 4.0},
                                  {"model", "dlt"},
                                  {"target", {{"x_axis_in_image", {-1, 0}}, {"y_axis_in_image", {0, 1}}}}};
  std::ofstream(directory / "dataset.json") << dataset.dump(2);

  ASSERT_EQ(run_tool({"calibrate-scanner", (directory / "dataset.json").string(), "--output",
                      (directory / "scanner.json").string()},
                     directory),
            0);
  const auto calibration = calib::read_scanner_calibration((directory / "scanner.json").string());
  EXPECT_NEAR(calibration.camera->intrinsics().fx_px / 3293.8, 1.0, 2e-3);
  EXPECT_NEAR(calibration.camera->intrinsics().fy_px / 3291.5, 1.0, 2e-3);
  EXPECT_LT((calibration.laser_plane.normal - plane.normal).norm(), 2e-3);

  // stripe -> triangulate on the laser image at stage 0: the points lie on the block (Z = 0) and the plane.
  ASSERT_EQ(run_tool({"stripe", (directory / "laser_0.png").string(), "--output", (directory / "stripe.csv").string()},
                     directory),
            0);
  ASSERT_EQ(run_tool({"triangulate", (directory / "stripe.csv").string(), "--calibration",
                      (directory / "scanner.json").string(), "--output", (directory / "points.csv").string()},
                     directory),
            0);
  std::ifstream points(directory / "points.csv");
  std::string line;
  std::getline(points, line);
  EXPECT_EQ(line, "x_mm,y_mm,z_mm");
  int count = 0;
  double sum_squares = 0.0;
  while (std::getline(points, line)) {
    double x = 0, y = 0, z = 0;
    char c1 = 0, c2 = 0;
    std::istringstream(line) >> x >> c1 >> y >> c2 >> z;
    sum_squares += z * z;
    EXPECT_NEAR(plane.signed_distance_mm({x, y, z}), 0.0, 0.05);
    ++count;
  }
  EXPECT_GT(count, 900);
  EXPECT_LT(std::sqrt(sum_squares / count), 0.02);  // depth error against the block, mm

  // Bad input: a missing image is a clear failure, not a crash; a bad option is a usage error.
  std::ofstream(directory / "bad.json")
      << R"({"images": [{"file": "missing.png", "kind": "target", "stage_position_mm": 0}]})";
  EXPECT_EQ(run_tool({"calibrate-scanner", (directory / "bad.json").string()}, directory), 1);
  EXPECT_EQ(run_tool({"stripe", (directory / "laser_0.png").string(), "--format", "xml"}, directory), 2);
}

}  // namespace
}  // namespace scancell
