#include "scan/point_cloud_io.h"

#include <gtest/gtest.h>

#include <fstream>

#include "support/temp_directory.h"

namespace scancell::scan {
namespace {

TEST(PointCloudIo, PlyAndXyzRoundTrip) {
  scancell::testing::TempDirectory directory;
  const std::vector<Vector3> points = {Vector3(1.25, -2.5, 1532.271), Vector3(0.0, 1e-6, -3.0)};
  for (const char* name : {"cloud.ply", "cloud.xyz"}) {
    const std::string path = (directory / name).string();
    write_point_cloud(path, points);
    const auto read = read_point_cloud(path);
    ASSERT_EQ(read.size(), points.size());
    for (std::size_t i = 0; i < points.size(); ++i) EXPECT_LT((read[i] - points[i]).norm(), 1e-7) << name;
  }
}

TEST(PointCloudIo, AsciiPlyWithExtraPropertiesAndBadFiles) {
  scancell::testing::TempDirectory directory;
  const std::string path = (directory / "ascii.ply").string();
  std::ofstream(path) << "ply\nformat ascii 1.0\nelement vertex 2\nproperty float nx\nproperty float x\n"
                         "property float y\nproperty float z\nproperty uchar red\nend_header\n"
                         "9 1 2 3 255\n9 4 5 6 0\n";
  const auto points = read_point_cloud(path);
  ASSERT_EQ(points.size(), 2u);
  EXPECT_EQ(points[1], Vector3(4, 5, 6));
  const std::string truncated = (directory / "bad.ply").string();
  std::ofstream(truncated) << "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                              "property float z\nend_header\n1 2 3\n";
  EXPECT_THROW(read_point_cloud(truncated), std::runtime_error);
  const std::string garbage = (directory / "bad.xyz").string();
  std::ofstream(garbage) << "1 2 three\n";
  EXPECT_THROW(read_point_cloud(garbage), std::runtime_error);
  EXPECT_THROW(read_point_cloud((directory / "missing.xyz").string()), std::runtime_error);
  EXPECT_THROW(read_point_cloud((directory / "cloud.obj").string()), std::runtime_error);
}

}  // namespace
}  // namespace scancell::scan
