#include "base/crc32.h"

#include <gtest/gtest.h>

#include <fstream>
#include <stdexcept>

#include "support/temp_directory.h"

namespace scancell::base {
namespace {

// The standard check value of CRC-32 (ISO-HDLC, zlib's) is that of "123456789": cbf43926.
TEST(Crc32, MatchesTheStandardCheckValue) {
  EXPECT_EQ(crc32_hex("123456789"), "cbf43926");
  EXPECT_EQ(crc32_hex(""), "00000000");
}

TEST(Crc32, AFileReadInPiecesHasTheCrcOfItsBytes) {
  testing::TempDirectory directory;
  // Longer than the 1 MiB read buffer, so the running CRC crosses pieces.
  std::string bytes(3 * (1 << 20) + 17, '\0');
  for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>((i * 7919) >> 3);
  const auto path = directory.path() / "cloud.ply";
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  EXPECT_EQ(crc32_hex_of_file(path), crc32_hex(bytes));
}

TEST(Crc32, AMissingFileIsNamedInTheError) {
  testing::TempDirectory directory;
  try {
    crc32_hex_of_file(directory.path() / "absent.ply");
    FAIL() << "no error";
  } catch (const std::runtime_error& error) {
    EXPECT_NE(std::string(error.what()).find("absent.ply"), std::string::npos) << error.what();
  }
}

}  // namespace
}  // namespace scancell::base
