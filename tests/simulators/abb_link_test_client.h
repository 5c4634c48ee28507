#pragma once
// A blocking scanlink client for the simulator's tests: plain POSIX sockets, every read with a deadline.
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "drivers/abb/scanlink_protocol.h"

namespace scancell::simulators::testing {

struct Frame {
  drivers::abb::FrameHeader header;
  std::vector<std::uint8_t> payload;
};

class AbbLinkTestClient {
 public:
  explicit AbbLinkTestClient(std::uint16_t port);
  ~AbbLinkTestClient();
  AbbLinkTestClient(const AbbLinkTestClient&) = delete;
  AbbLinkTestClient& operator=(const AbbLinkTestClient&) = delete;

  void send_bytes(const std::vector<std::uint8_t>& bytes);
  void send(drivers::abb::MessageType type, std::uint32_t sequence, const std::vector<std::uint8_t>& payload = {});
  // The next frame, or nothing on timeout or when the peer closed.
  std::optional<Frame> read(std::chrono::milliseconds timeout = std::chrono::seconds(3));
  // Sends and returns the frame with the same type and sequence (other frames are kept for read()).
  std::optional<Frame> request(drivers::abb::MessageType type, std::uint32_t sequence,
                               const std::vector<std::uint8_t>& payload = {},
                               std::chrono::milliseconds timeout = std::chrono::seconds(3));
  bool closed_by_peer(std::chrono::milliseconds timeout);

 private:
  bool read_exact(std::uint8_t* data, std::size_t size, std::chrono::steady_clock::time_point deadline);
  int fd_ = -1;
  std::vector<Frame> pending_;
};

}  // namespace scancell::simulators::testing
