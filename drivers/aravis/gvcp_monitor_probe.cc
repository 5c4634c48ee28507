#include "drivers/aravis/gvcp_monitor_probe.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>

namespace scancell::drivers::aravis {

namespace {

constexpr std::uint16_t kGvcpPort = 3956;
constexpr std::uint8_t kGvcpKey = 0x42;          // every GVCP command starts with it
constexpr std::uint8_t kFlagAcknowledge = 0x01;  // the device must answer
constexpr std::uint16_t kReadRegisterCommand = 0x0080;
constexpr std::uint16_t kReadRegisterAck = 0x0081;
constexpr std::uint32_t kControlChannelPrivilege = 0x0A00;

// A request id of its own for each probe (0 is not allowed).
std::uint16_t next_request_id() {
  static std::atomic<std::uint16_t> counter{0x5C00};
  std::uint16_t id = counter.fetch_add(1);
  return id == 0 ? counter.fetch_add(1) : id;
}

// The socket closes with the probe, whichever way it ends.
struct Socket {
  int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  ~Socket() {
    if (fd >= 0) ::close(fd);
  }
};

}  // namespace

std::array<std::uint8_t, 12> read_register_command(std::uint16_t request_id, std::uint32_t address) {
  // Header: key, flags, command, payload length, request id (big-endian); then one register address.
  return {kGvcpKey,
          kFlagAcknowledge,
          static_cast<std::uint8_t>(kReadRegisterCommand >> 8),
          static_cast<std::uint8_t>(kReadRegisterCommand & 0xFF),
          0,
          4,
          static_cast<std::uint8_t>(request_id >> 8),
          static_cast<std::uint8_t>(request_id & 0xFF),
          static_cast<std::uint8_t>(address >> 24),
          static_cast<std::uint8_t>(address >> 16),
          static_cast<std::uint8_t>(address >> 8),
          static_cast<std::uint8_t>(address)};
}

bool is_read_register_ack(std::span<const std::uint8_t> packet, std::uint16_t request_id) {
  // Acknowledgement header: status, answer, payload length, ack id. Any status is an answer: a device that
  // refuses the read is still there.
  if (packet.size() < 8) return false;
  const auto word = [&](std::size_t at) { return static_cast<std::uint16_t>(packet[at] << 8 | packet[at + 1]); };
  return word(2) == kReadRegisterAck && word(6) == request_id;
}

ProbeAnswer probe_camera(const std::string& address, const GvcpMonitorProbeOptions& options) {
  sockaddr_in camera{};
  camera.sin_family = AF_INET;
  camera.sin_port = htons(kGvcpPort);
  if (::inet_pton(AF_INET, address.c_str(), &camera.sin_addr) != 1) return ProbeAnswer::unavailable;
  Socket socket;
  if (socket.fd < 0) return ProbeAnswer::unavailable;
  // A late answer to an earlier try still says the camera is there.
  std::array<std::uint16_t, 16> sent{};
  const int tries = std::clamp(options.tries, 1, static_cast<int>(sent.size()));
  for (int attempt = 0; attempt < tries; ++attempt) {
    const std::uint16_t request_id = next_request_id();
    sent[static_cast<std::size_t>(attempt)] = request_id;
    const auto command = read_register_command(request_id, kControlChannelPrivilege);
    if (::sendto(socket.fd, command.data(), command.size(), 0, reinterpret_cast<const sockaddr*>(&camera),
                 sizeof camera) != static_cast<ssize_t>(command.size())) {
      return ProbeAnswer::unavailable;
    }
    const auto until = std::chrono::steady_clock::now() + options.per_try;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(until - std::chrono::steady_clock::now());
      if (left.count() <= 0) break;
      pollfd wait{socket.fd, POLLIN, 0};
      if (::poll(&wait, 1, static_cast<int>(left.count())) <= 0) break;
      std::array<std::uint8_t, 64> reply{};
      const ssize_t got = ::recv(socket.fd, reply.data(), reply.size(), 0);
      const std::span<const std::uint8_t> packet(reply.data(), got > 0 ? static_cast<std::size_t>(got) : 0);
      for (int i = 0; i <= attempt; ++i) {
        if (is_read_register_ack(packet, sent[static_cast<std::size_t>(i)])) return ProbeAnswer::answered;
      }
      // Anything else (stray bytes, another application's answer): keep waiting for ours.
    }
  }
  return ProbeAnswer::silent;
}

}  // namespace scancell::drivers::aravis
