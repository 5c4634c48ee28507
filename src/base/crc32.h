#pragma once
// CRC-32 (zlib's polynomial, as in PNG and gzip) as 8 lower-case hex digits: what a cloud record's `crc32`
// and cloud.read's chunks carry (api/PROTOCOL.md), so a client can check with zlib.crc32 or `crc32(1)`.

#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>

namespace scancell::base {

std::string crc32_hex(std::string_view bytes);

// The CRC-32 of a whole file, read in 1 MiB pieces. Throws std::runtime_error naming the file when it
// cannot be opened or read to its end.
std::string crc32_hex_of_file(const std::filesystem::path& path);

}  // namespace scancell::base
