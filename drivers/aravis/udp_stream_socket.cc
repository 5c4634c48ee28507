#include "drivers/aravis/udp_stream_socket.h"

#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <climits>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace scancell::drivers::aravis {

namespace {

std::vector<std::string_view> fields_of(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t at = 0;
  while (at < line.size()) {
    while (at < line.size() && (line[at] == ' ' || line[at] == '\t')) ++at;
    const std::size_t start = at;
    while (at < line.size() && line[at] != ' ' && line[at] != '\t') ++at;
    if (at > start) fields.push_back(line.substr(start, at - start));
  }
  return fields;
}

template <typename T>
bool parse(std::string_view text, T& value, int base) {
  const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), value, base);
  return error == std::errc() && end == text.data() + text.size();
}

std::string read_small_file(const char* path) {
  std::ifstream file(path);
  std::ostringstream text;
  text << file.rdbuf();
  return text.str();
}

}  // namespace

std::optional<UdpSocketEntry> udp_socket_in(std::string_view text, std::uint16_t port) {
  // "sl local_address rem_address st tx_queue:rx_queue tr:tm->when retrnsmt uid timeout inode ref pointer
  // drops": 13 fields; local_address is ADDRESS:PORT in hex.
  constexpr std::size_t kFields = 13, kLocalAddress = 1, kInode = 9, kDrops = 12;
  while (!text.empty()) {
    const std::size_t end = text.find('\n');
    const std::string_view line = text.substr(0, end);
    text = end == std::string_view::npos ? std::string_view() : text.substr(end + 1);
    const auto fields = fields_of(line);
    if (fields.size() != kFields) continue;
    const std::string_view local = fields[kLocalAddress];
    const std::size_t colon = local.rfind(':');
    std::uint32_t local_port = 0;
    UdpSocketEntry entry;
    if (colon == std::string_view::npos || !parse(local.substr(colon + 1), local_port, 16)) continue;
    if (local_port != port) continue;
    if (!parse(fields[kInode], entry.inode, 10) || !parse(fields[kDrops], entry.drops, 10)) continue;
    return entry;
  }
  return std::nullopt;
}

std::optional<UdpSocketEntry> udp_socket(std::uint16_t port) {
  if (auto entry = udp_socket_in(read_small_file("/proc/self/net/udp"), port)) return entry;
  return udp_socket_in(read_small_file("/proc/self/net/udp6"), port);
}

std::optional<int> descriptor_of_socket(std::uint64_t inode) {
  const std::string wanted = "socket:[" + std::to_string(inode) + "]";
  std::error_code error;
  for (const auto& entry : std::filesystem::directory_iterator("/proc/self/fd", error)) {
    std::error_code link_error;
    const auto target = std::filesystem::read_symlink(entry.path(), link_error);
    if (link_error || target.native() != wanted) continue;
    int fd = -1;
    if (parse(std::string_view(entry.path().filename().native()), fd, 10)) return fd;
  }
  return std::nullopt;
}

std::optional<std::uint64_t> receive_buffer_ceiling_bytes() {
  std::string text = read_small_file("/proc/sys/net/core/rmem_max");
  while (!text.empty() && (text.back() == '\n' || text.back() == ' ')) text.pop_back();
  std::uint64_t value = 0;
  if (text.empty() || !parse(std::string_view(text), value, 10)) return std::nullopt;
  return value;
}

std::optional<std::uint64_t> set_receive_buffer(int fd, std::uint64_t bytes) {
  int asked = static_cast<int>(std::min<std::uint64_t>(bytes, INT_MAX / 2));
  if (::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &asked, sizeof asked) != 0) return std::nullopt;
  int got = 0;
  socklen_t length = sizeof got;
  if (::getsockopt(fd, SOL_SOCKET, SO_RCVBUF, &got, &length) != 0 || got < 0) return std::nullopt;
  return static_cast<std::uint64_t>(got);
}

}  // namespace scancell::drivers::aravis
