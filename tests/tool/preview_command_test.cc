// scancell-tool preview: a cloud file to the scan preview picture, by height or by distance to a sphere.
#include <sys/wait.h>

#include <gtest/gtest.h>

#include <random>

#include <opencv2/imgcodecs.hpp>

#include "scan/point_cloud_io.h"
#include "support/child_process.h"
#include "support/temp_directory.h"

namespace scancell {
namespace {

int run_preview(const std::vector<std::string>& arguments, const testing::TempDirectory& directory) {
  std::vector<std::string> argv = {std::string(SCANCELL_BINARY_DIR) + "/src/tool/scancell-tool", "preview"};
  argv.insert(argv.end(), arguments.begin(), arguments.end());
  testing::ChildProcess child(argv, (directory / "tool.log").string());
  const auto status = child.wait(std::chrono::seconds(60));
  return status && WIFEXITED(*status) ? WEXITSTATUS(*status) : -1;
}

TEST(PreviewCommand, RendersACloudFileByDistanceToASphere) {
  testing::TempDirectory directory;
  std::mt19937 random(5);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<geometry::Vector3> points;
  const geometry::Vector3 centre(1250, 150, 450);
  for (int i = 0; i < 20000; ++i) {
    geometry::Vector3 d(normal(random), normal(random), std::abs(normal(random)));
    points.push_back(centre + (15.38 + 0.02 * normal(random)) * d.normalized());
  }
  const auto cloud = (directory / "sphere.ply").string();
  scan::write_point_cloud(cloud, points);
  const auto picture = (directory / "preview.png").string();
  ASSERT_EQ(run_preview({cloud, "--output", picture, "--sphere-center", "1250,150,450", "--sphere-radius-mm", "15.38"},
                        directory),
            0);
  const cv::Mat image = cv::imread(picture, cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 1380);
  EXPECT_EQ(image.rows, 560);
  cv::Scalar mean, deviation;
  cv::meanStdDev(image, mean, deviation);
  EXPECT_GT(deviation[0] + deviation[1] + deviation[2], 30.0);  // not blank
  // By height too; and bad input is a usage error (exit 2) that writes nothing.
  EXPECT_EQ(run_preview({cloud, "--output", (directory / "height.png").string()}, directory), 0);
  EXPECT_EQ(run_preview({cloud, "--output", (directory / "bad.png").string(), "--sphere-center", "1,2"}, directory), 2);
  EXPECT_EQ(run_preview({cloud, "--output", (directory / "bad.png").string(), "--sphere-center", "1,2,3",
                         "--sphere-radius-mm", "-1"},
                        directory),
            2);
  EXPECT_FALSE(std::filesystem::exists(directory / "bad.png"));
  EXPECT_EQ(
      run_preview({(directory / "missing.ply").string(), "--output", (directory / "bad.png").string()}, directory), 1);
}

}  // namespace
}  // namespace scancell
