#include "abb_link_test_client.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <stdexcept>

namespace scancell::simulators::testing {

AbbLinkTestClient::AbbLinkTestClient(std::uint16_t port) {
  fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(port);
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd_, reinterpret_cast<sockaddr*>(&address), sizeof address) != 0) {
    ::close(fd_);
    throw std::runtime_error("cannot connect to 127.0.0.1:" + std::to_string(port));
  }
  int one = 1;
  ::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
}

AbbLinkTestClient::~AbbLinkTestClient() {
  if (fd_ >= 0) ::close(fd_);
}

void AbbLinkTestClient::send_bytes(const std::vector<std::uint8_t>& bytes) {
  std::size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(fd_, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) throw std::runtime_error("send failed");
    sent += static_cast<std::size_t>(n);
  }
}

void AbbLinkTestClient::send(drivers::abb::MessageType type, std::uint32_t sequence,
                             const std::vector<std::uint8_t>& payload) {
  send_bytes(drivers::abb::encode_frame(type, sequence, 0, payload));
}

bool AbbLinkTestClient::read_exact(std::uint8_t* data, std::size_t size,
                                   std::chrono::steady_clock::time_point deadline) {
  std::size_t got = 0;
  while (got < size) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    pollfd descriptor{fd_, POLLIN, 0};
    if (::poll(&descriptor, 1, static_cast<int>(left.count())) <= 0) return false;
    const ssize_t n = ::recv(fd_, data + got, size - got, 0);
    if (n <= 0) return false;
    got += static_cast<std::size_t>(n);
  }
  return true;
}

std::optional<Frame> AbbLinkTestClient::read(std::chrono::milliseconds timeout) {
  if (!pending_.empty()) {
    Frame frame = pending_.front();
    pending_.erase(pending_.begin());
    return frame;
  }
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::uint8_t header_bytes[drivers::abb::kHeaderBytes];
  if (!read_exact(header_bytes, sizeof header_bytes, deadline)) return std::nullopt;
  Frame frame;
  frame.header = drivers::abb::decode_header(header_bytes);
  if (!drivers::abb::length_allowed(frame.header.length)) return std::nullopt;
  frame.payload.resize(frame.header.length - drivers::abb::kMinLength);
  if (!frame.payload.empty() && !read_exact(frame.payload.data(), frame.payload.size(), deadline)) return std::nullopt;
  return frame;
}

std::optional<Frame> AbbLinkTestClient::request(drivers::abb::MessageType type, std::uint32_t sequence,
                                                const std::vector<std::uint8_t>& payload,
                                                std::chrono::milliseconds timeout) {
  send(type, sequence, payload);
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::vector<Frame> others;
  std::optional<Frame> found;
  while (!found) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    std::optional<Frame> frame;
    {
      // Only read from the socket here: frames kept from earlier stay for read().
      auto saved = std::move(pending_);
      pending_.clear();
      frame = read(left);
      pending_ = std::move(saved);
    }
    if (!frame) break;
    if (frame->header.type == drivers::abb::type_code(type) && frame->header.sequence == sequence) {
      found = frame;
    } else {
      others.push_back(*frame);
    }
  }
  pending_.insert(pending_.end(), others.begin(), others.end());
  return found;
}

bool AbbLinkTestClient::closed_by_peer(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    pollfd descriptor{fd_, POLLIN, 0};
    if (::poll(&descriptor, 1, 50) > 0) {
      std::uint8_t byte;
      const ssize_t n = ::recv(fd_, &byte, 1, 0);
      if (n == 0) return true;
      if (n < 0) return true;
    }
  }
  return false;
}

}  // namespace scancell::simulators::testing
