#pragma once
// A blocking line-based TCP client for API tests (plain POSIX sockets, every read with a deadline).
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace scancell::testing {

class LineClient {
 public:
  LineClient(const std::string& host, std::uint16_t port);
  ~LineClient();
  LineClient(const LineClient&) = delete;
  LineClient& operator=(const LineClient&) = delete;

  void send_raw(const std::string& bytes);
  void send_line(const std::string& line) { send_raw(line + "\n"); }
  // The next line, or nothing when none arrives before the timeout or the peer closed.
  std::optional<std::string> read_line(std::chrono::milliseconds timeout = std::chrono::seconds(5));
  std::optional<nlohmann::json> read_json(std::chrono::milliseconds timeout = std::chrono::seconds(5));
  // Sends a request with the next id and returns the reply with that id (notifications are skipped).
  nlohmann::json call(const std::string& method, const nlohmann::json& params = nlohmann::json::object());
  bool closed_by_peer(std::chrono::milliseconds timeout);

 private:
  int fd_ = -1;
  std::string buffer_;
  int next_id_ = 1;
};

}  // namespace scancell::testing
