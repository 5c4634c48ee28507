// The clouds the daemon and the tool write open in the tools users have: the header is valid binary PLY,
// and Open3D (Debian's python3-open3d) reads the same points (skipped when it is not installed).
#include <gtest/gtest.h>

#include <cstdlib>
#include <random>

#include "scan/point_cloud_io.h"
#include "scan/streaming_ply_writer.h"
#include "support/temp_directory.h"

namespace scancell {
namespace {

using geometry::Vector3;

std::vector<Vector3> seeded_points(std::size_t count) {
  std::mt19937 random(88);
  std::uniform_real_distribution<double> coordinate(-800.0, 800.0);
  std::vector<Vector3> points;
  for (std::size_t i = 0; i < count; ++i)
    points.emplace_back(coordinate(random), coordinate(random), coordinate(random));
  return points;
}

// Runs tests/clouds/check_ply.py; returns its exit code (77: skipped).
int check_ply(const std::filesystem::path& file, std::size_t points, bool open3d) {
  const std::string command = std::string("/usr/bin/python3 ") + SCANCELL_SOURCE_DIR + "/tests/clouds/check_ply.py " +
                              (open3d ? "--open3d " : "") + "'" + file.string() + "' " + std::to_string(points);
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

class CloudFiles : public ::testing::TestWithParam<bool> {
 protected:
  // The daemon's streaming writer (GetParam() true) or the tool's whole-cloud writer.
  std::filesystem::path write(const std::vector<Vector3>& points) {
    const auto path = directory.path() / "cloud.ply";
    if (GetParam()) {
      scan::StreamingPlyWriter writer(path.string());
      for (std::size_t i = 0; i < points.size(); i += 1000) {
        writer.add(std::vector<Vector3>(points.begin() + i, points.begin() + std::min(points.size(), i + 1000)));
        writer.flush();
      }
      writer.finish();
    } else {
      scan::write_point_cloud(path.string(), points);
    }
    return path;
  }
  testing::TempDirectory directory;
};

TEST_P(CloudFiles, HeaderIsValidBinaryPly) {
  const auto points = seeded_points(12345);
  const auto path = write(points);
  EXPECT_EQ(check_ply(path, points.size(), false), 0);
  // And it reads back to the same points (float32 in the streaming file: 0.1 µm at 1 m).
  const auto read = scan::read_point_cloud(path.string());
  ASSERT_EQ(read.size(), points.size());
  for (std::size_t i = 0; i < points.size(); i += 997) EXPECT_LT((read[i] - points[i]).norm(), 1e-3);
  // A check that cannot fail is no check: a truncated file is refused.
  std::filesystem::resize_file(path, std::filesystem::file_size(path) - 5);
  EXPECT_EQ(check_ply(path, points.size(), false), 1);
}

TEST_P(CloudFiles, OpensInOpen3d) {
  const auto points = seeded_points(5000);
  const int code = check_ply(write(points), points.size(), true);
  if (code == 77) GTEST_SKIP() << "python3-open3d is not installed (scripts/setup.sh installs it)";
  EXPECT_EQ(code, 0);
}

INSTANTIATE_TEST_SUITE_P(Writers, CloudFiles, ::testing::Values(true, false),
                         [](const auto& info) { return info.param ? "StreamingPlyWriter" : "WritePointCloud"; });

}  // namespace
}  // namespace scancell
