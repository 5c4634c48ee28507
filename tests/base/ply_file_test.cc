#include "base/ply_file.h"

#include <fstream>
#include <limits>

#include <gtest/gtest.h>

#include "support/temp_directory.h"

namespace scancell::base {
namespace {

std::string write_file(const std::filesystem::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
  return path.string();
}

std::string refusal(const std::string& path) {
  try {
    read_ply(path);
  } catch (const std::runtime_error& error) {
    return error.what();
  }
  return {};
}

PlyMesh two_triangles() {
  PlyMesh mesh;
  mesh.vertices = {{0, 0, 0}, {1.5, 0, 0}, {1.5, 2.25, -3}, {0, 2.25, 1e-3}};
  mesh.triangles = {{0, 1, 2}, {0, 2, 3}};
  return mesh;
}

TEST(PlyFile, EveryEncodingReadsBackWhatWasWritten) {
  testing::TempDirectory directory{"ply"};
  const PlyMesh mesh = two_triangles();
  for (const PlyEncoding encoding : {PlyEncoding::ascii, PlyEncoding::binary_float32, PlyEncoding::binary_float64}) {
    const std::string path = (directory / "mesh.ply").string();
    write_ply(path, mesh, encoding, "test");
    const PlyMesh back = read_ply(path);
    ASSERT_EQ(back.vertices.size(), 4u);
    for (std::size_t i = 0; i < 4; ++i) {
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(back.vertices[i][k], mesh.vertices[i][k], 1e-6);
    }
    EXPECT_EQ(back.triangles, mesh.triangles);
  }
}

TEST(PlyFile, ReadsBigEndianOtherPropertiesQuadsAndSkipsOtherElements) {
  testing::TempDirectory directory{"ply"};
  std::string bytes =
      "ply\r\nformat binary_big_endian 1.0\r\ncomment from another tool\r\nelement camera 1\r\nproperty uchar id\r\n"
      "element vertex 4\r\nproperty uchar red\r\nproperty short z\r\nproperty int x\r\nproperty float y\r\n"
      "element face 1\r\nproperty list uchar uint vertex_indices\r\nend_header\r\n";
  bytes += '\x07';  // the camera
  auto big = [&](const void* data, std::size_t size) {
    for (std::size_t i = size; i-- > 0;) bytes += static_cast<const char*>(data)[i];
  };
  for (int i = 0; i < 4; ++i) {
    bytes += '\xff';
    const std::int16_t z = static_cast<std::int16_t>(-i);
    const std::int32_t x = 10 * i;
    const float y = 0.5f * static_cast<float>(i);
    big(&z, 2);
    big(&x, 4);
    big(&y, 4);
  }
  bytes += '\x04';
  for (std::uint32_t index : {0u, 1u, 2u, 3u}) big(&index, 4);
  const PlyMesh mesh = read_ply(write_file(directory / "big.ply", bytes));
  ASSERT_EQ(mesh.vertices.size(), 4u);
  EXPECT_EQ(mesh.vertices[3], (std::array<double, 3>{30, 1.5, -3}));
  // A quad becomes a fan of two triangles.
  EXPECT_EQ(mesh.triangles, (std::vector<std::array<std::uint32_t, 3>>{{0, 1, 2}, {0, 2, 3}}));
}

TEST(PlyFile, HostileOrBrokenFilesAreRefusedWithTheReasonAndNothingHuge) {
  testing::TempDirectory directory{"ply"};
  const std::string head = "ply\nformat binary_little_endian 1.0\n";
  // A count no file of this size can hold: refused before anything is allocated.
  EXPECT_NE(refusal(write_file(directory / "a.ply", head + "element vertex 1000000000000\nproperty float x\n"
                                                           "property float y\nproperty float z\nend_header\n"))
                .find("cannot hold"),
            std::string::npos);
  EXPECT_NE(refusal(write_file(directory / "b.ply", head +
                                                        "element vertex 2\nproperty float x\nproperty float y\n"
                                                        "property float z\nend_header\n" +
                                                        std::string(12, '\0')))
                .find("cannot hold"),
            std::string::npos);
  EXPECT_NE(refusal(write_file(directory / "b2.ply",
                               "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                               "property float y\nproperty float z\nend_header\n1 2 3\n4 5\n      \n"))
                .find("truncated"),
            std::string::npos);
  EXPECT_NE(refusal(write_file(directory / "c.ply", "PLY\n")).find("not a PLY file"), std::string::npos);
  EXPECT_NE(refusal(write_file(directory / "d.ply",
                               head + "element vertex 1\nproperty float x\nend_header\n" + std::string(4, '\0')))
                .find("no x, y, z"),
            std::string::npos);
  EXPECT_NE(refusal(write_file(directory / "e.ply",
                               "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                               "property float y\nproperty float z\nelement face 1\n"
                               "property list uchar int vertex_indices\nend_header\n0 0 0\n3 0 0 9\n"))
                .find("refers to vertex 9"),
            std::string::npos);
  EXPECT_NE(refusal(write_file(directory / "f.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"))
                .find("end_header"),
            std::string::npos);
  EXPECT_NE(refusal((directory / "missing.ply").string()).find("cannot open"), std::string::npos);
}

// Found by reading the reader for its fuzzer (issue 15 review): an element of records with no property passed
// the size bound (each record takes no byte), so a 70-byte file could claim 10^18 of them and loop that often;
// a header of one endless line was read whole; a NaN vertex was taken.
TEST(PlyFile, EndlessRecordsEndlessLinesAndNonFiniteVerticesAreRefused) {
  const std::string head = "ply\nformat binary_little_endian 1.0\n";
  const auto refusal_of = [](const std::string& bytes) {
    try {
      read_ply_bytes(bytes, "input.ply");
    } catch (const std::runtime_error& error) {
      return std::string(error.what());
    }
    return std::string();
  };
  EXPECT_NE(refusal_of(head + "element junk 1000000000000000000\nend_header\n").find("records of no property"),
            std::string::npos);
  EXPECT_NE(refusal_of(head + "element face 1000000000000000000\nend_header\n").find("records of no property"),
            std::string::npos);
  EXPECT_NE(refusal_of(head + "comment " + std::string(100000, 'x') + "\nend_header\n").find("longer than 4096"),
            std::string::npos);
  EXPECT_NE(refusal_of("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                       "property float z\nend_header\n1 2 1e999\n")
                .find("not a number in the vertices"),
            std::string::npos);
  float nan_vertex[3] = {1.0f, std::numeric_limits<float>::quiet_NaN(), 0.0f};
  EXPECT_NE(refusal_of(head + "element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n" +
                       std::string(reinterpret_cast<const char*>(nan_vertex), sizeof nan_vertex))
                .find("not finite"),
            std::string::npos);
  // An element of zero records and no property is harmless and still read.
  const PlyMesh mesh = read_ply_bytes(head +
                                          "element vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
                                          "element empty 0\nend_header\n" +
                                          std::string(12, '\0'),
                                      "input.ply");
  EXPECT_EQ(mesh.vertices.size(), 1u);
}

TEST(PlyFile, HeaderWithAFixedWidthCountSaysWhereTheCountIs) {
  std::size_t offset = 0;
  const std::string header = ply_header(PlyEncoding::binary_float32, 42, 0, "c", 12, &offset);
  EXPECT_EQ(header.substr(offset, 13), "000000000042\n");
  EXPECT_NE(header.find("property float z\nend_header\n"), std::string::npos);
}

}  // namespace
}  // namespace scancell::base
