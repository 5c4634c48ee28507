#include "base/crc32.h"

#include <zlib.h>

#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <vector>

namespace scancell::base {

namespace {

std::string hex(uLong crc) {
  char text[9];
  std::snprintf(text, sizeof text, "%08lx", static_cast<unsigned long>(crc & 0xffffffffUL));
  return text;
}

// zlib takes a uInt length: feed a longer buffer in pieces that fit.
uLong update(uLong crc, const char* data, std::size_t size) {
  constexpr std::size_t kPiece = std::size_t{1} << 30;
  while (size > 0) {
    const std::size_t piece = size < kPiece ? size : kPiece;
    crc = ::crc32(crc, reinterpret_cast<const Bytef*>(data), static_cast<uInt>(piece));
    data += piece;
    size -= piece;
  }
  return crc;
}

}  // namespace

std::string crc32_hex(std::string_view bytes) {
  return hex(update(::crc32(0L, Z_NULL, 0), bytes.data(), bytes.size()));
}

std::string crc32_hex_of_file(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) throw std::runtime_error("cannot open " + path.string() + " to compute its CRC-32");
  std::vector<char> buffer(std::size_t{1} << 20);
  uLong crc = ::crc32(0L, Z_NULL, 0);
  while (file) {
    file.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    crc = update(crc, buffer.data(), static_cast<std::size_t>(file.gcount()));
  }
  if (!file.eof()) throw std::runtime_error("cannot read " + path.string() + " to its end to compute its CRC-32");
  return hex(crc);
}

}  // namespace scancell::base
