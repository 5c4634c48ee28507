#include "scan/streaming_ply_writer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "scan/point_cloud_io.h"
#include "support/temp_directory.h"

namespace scancell::scan {
namespace {

TEST(StreamingPlyWriter, WritesACloudThatPointCloudIoReads) {
  testing::TempDirectory directory;
  const std::string path = (directory / "cloud.ply").string();
  std::vector<Vector3> points;
  for (int i = 0; i < 10000; ++i) points.emplace_back(i * 0.5, -i * 0.25, 1000.0 + i * 0.001);
  std::int64_t size = 0;
  {
    StreamingPlyWriter writer(path, 1000);
    writer.add(points);
    EXPECT_EQ(writer.point_count(), 10000);
    size = writer.finish();
  }
  EXPECT_EQ(static_cast<std::uintmax_t>(size), std::filesystem::file_size(path));
  const auto read = read_point_cloud(path);
  ASSERT_EQ(read.size(), points.size());
  for (std::size_t i = 0; i < points.size(); i += 997) EXPECT_LT((read[i] - points[i]).norm(), 1e-3);
}

TEST(StreamingPlyWriter, IsAValidCloudAtEveryFlush) {
  testing::TempDirectory directory;
  const std::string path = (directory / "partial.ply").string();
  StreamingPlyWriter writer(path, 100);
  for (int i = 0; i < 250; ++i) writer.add(Vector3(i, i, i));
  // Two flushes have happened (200 points); the file says so while the writer is still open.
  EXPECT_EQ(read_point_cloud(path).size(), 200u);
  writer.flush();
  EXPECT_EQ(read_point_cloud(path).size(), 250u);
}

TEST(StreamingPlyWriter, RefusesAnUnwritablePath) {
  EXPECT_THROW(StreamingPlyWriter("/nonexistent-dir/x.ply"), std::runtime_error);
}

}  // namespace
}  // namespace scancell::scan
