#include "api/json_rpc_server.h"

#include <array>
#include <cstring>
#include <deque>
#include <unordered_map>

#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <spdlog/spdlog.h>

namespace scancell::api {
namespace {

using boost::asio::ip::tcp;

// Read in fixed chunks; a line is assembled up to max_line_bytes and never beyond.
constexpr std::size_t kReadChunkBytes = 64 * 1024;

}  // namespace

std::string ServerOptions::Check() const {
  if (host.empty()) return "api.host is empty";
  if (max_line_bytes < 1024) return "api.max_line_bytes must be at least 1024";
  if (max_queued_bytes < max_line_bytes) return "api.max_queued_bytes must be at least api.max_line_bytes";
  if (max_clients == 0) return "api.max_clients must be at least 1";
  return {};
}

class Connection;

struct JsonRpcServer::Impl : std::enable_shared_from_this<JsonRpcServer::Impl> {
  Impl(boost::asio::io_context& io_context, ServerOptions server_options, const MethodTable& method_table)
      : io(io_context), options(std::move(server_options)), methods(method_table), acceptor(io_context) {}

  void accept();
  void remove(std::uint64_t id) { connections.erase(id); }

  boost::asio::io_context& io;
  ServerOptions options;
  const MethodTable& methods;
  tcp::acceptor acceptor;
  std::unordered_map<std::uint64_t, std::shared_ptr<Connection>> connections;
  std::uint64_t next_id = 1;
  bool stopped = false;
};

class Connection : public std::enable_shared_from_this<Connection> {
 public:
  Connection(tcp::socket socket, std::uint64_t id, std::weak_ptr<JsonRpcServer::Impl> server)
      : socket_(std::move(socket)), id_(id), server_(std::move(server)) {
    boost::system::error_code ignored;
    const auto endpoint = socket_.remote_endpoint(ignored);
    peer_ = endpoint.address().to_string() + ":" + std::to_string(endpoint.port());
  }

  void start(const Json& hello_params) {
    send(make_notification("server.hello", hello_params));
    read();
  }

  void send(std::string message) {
    auto server = server_.lock();
    if (!server || closed_) return;
    message.push_back('\n');
    queued_bytes_ += message.size();
    if (queued_bytes_ > server->options.max_queued_bytes) {
      spdlog::warn("client {} is not reading its replies ({} bytes queued): dropped", peer_, queued_bytes_);
      close();
      return;
    }
    write_queue_.push_back(std::move(message));
    if (write_queue_.size() == 1) write_next();
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    boost::system::error_code ignored;
    socket_.shutdown(tcp::socket::shutdown_both, ignored);
    socket_.close(ignored);
    if (auto server = server_.lock()) server->remove(id_);
  }

 private:
  void read() {
    socket_.async_read_some(boost::asio::buffer(chunk_),
                            [self = shared_from_this()](const boost::system::error_code& error, std::size_t n) {
                              if (error) {
                                self->close();
                                return;
                              }
                              self->consume(n);
                              if (!self->closed_) self->read();
                            });
  }

  void consume(std::size_t n) {
    auto server = server_.lock();
    if (!server) return;
    const std::size_t max_line = server->options.max_line_bytes;
    std::size_t begin = 0;
    while (begin < n && !closed_) {
      const char* start = chunk_.data() + begin;
      const char* newline = static_cast<const char*>(std::memchr(start, '\n', n - begin));
      const std::size_t length = newline ? static_cast<std::size_t>(newline - start) : n - begin;
      if (!discarding_) {
        if (line_.size() + length > max_line) {
          // Too long: refuse it now, keep nothing of it, and skip to its end.
          discarding_ = true;
          discarded_bytes_ = line_.size();
          line_.clear();
          line_.shrink_to_fit();
        } else {
          line_.append(start, length);
        }
      }
      if (discarding_) discarded_bytes_ += length;
      if (!newline) break;
      begin += length + 1;
      if (discarding_) {
        send(make_error_reply(nullptr, error_code::kMessageTooLarge,
                              "line of " + std::to_string(discarded_bytes_) + " bytes exceeds the maximum of " +
                                  std::to_string(max_line) + " bytes"));
        discarding_ = false;
        discarded_bytes_ = 0;
        continue;
      }
      handle_line();
    }
  }

  void handle_line() {
    auto server = server_.lock();
    if (!line_.empty() && line_.back() == '\r') line_.pop_back();
    const bool blank = line_.find_first_not_of(" \t") == std::string::npos;
    if (!blank) {
      CallContext context;
      context.connection_id = id_;
      if (auto reply = server->methods.handle_line(line_, context)) send(std::move(*reply));
    }
    line_.clear();
    if (line_.capacity() > kReadChunkBytes) line_.shrink_to_fit();
  }

  void write_next() {
    boost::asio::async_write(socket_, boost::asio::buffer(write_queue_.front()),
                             [self = shared_from_this()](const boost::system::error_code& error, std::size_t) {
                               if (error) {
                                 self->close();
                                 return;
                               }
                               self->queued_bytes_ -= self->write_queue_.front().size();
                               self->write_queue_.pop_front();
                               if (!self->write_queue_.empty() && !self->closed_) self->write_next();
                             });
  }

  tcp::socket socket_;
  std::uint64_t id_;
  std::weak_ptr<JsonRpcServer::Impl> server_;
  std::string peer_;
  std::array<char, kReadChunkBytes> chunk_{};
  std::string line_;
  bool discarding_ = false;
  std::size_t discarded_bytes_ = 0;
  std::deque<std::string> write_queue_;
  std::size_t queued_bytes_ = 0;
  bool closed_ = false;
};

void JsonRpcServer::Impl::accept() {
  acceptor.async_accept([self = shared_from_this()](const boost::system::error_code& error, tcp::socket socket) {
    if (self->stopped) return;
    if (error) {
      spdlog::warn("accept failed: {}", error.message());
    } else if (self->connections.size() >= self->options.max_clients) {
      spdlog::warn("refusing a client: {} clients already connected (api.max_clients)", self->connections.size());
      boost::system::error_code ignored;
      const std::string refusal =
          make_error_reply(nullptr, error_code::kBusy, "too many clients connected") + "\n";
      socket.write_some(boost::asio::buffer(refusal), ignored);
      socket.close(ignored);
    } else {
      const std::uint64_t id = self->next_id++;
      auto connection = std::make_shared<Connection>(std::move(socket), id, self);
      self->connections.emplace(id, connection);
      Json hello = self->options.hello_params;
      hello["protocol_version"] = kProtocolVersion;
      connection->start(hello);
    }
    self->accept();
  });
}

JsonRpcServer::JsonRpcServer(boost::asio::io_context& io, ServerOptions options, const MethodTable& methods)
    : impl_(std::make_shared<Impl>(io, std::move(options), methods)) {
  if (const std::string problem = impl_->options.Check(); !problem.empty()) {
    throw std::runtime_error("invalid API options: " + problem);
  }
  const std::string address_text = impl_->options.host + ":" + std::to_string(impl_->options.port);
  try {
    const tcp::endpoint endpoint(boost::asio::ip::make_address(impl_->options.host), impl_->options.port);
    impl_->acceptor.open(endpoint.protocol());
    impl_->acceptor.set_option(tcp::acceptor::reuse_address(true));
    impl_->acceptor.bind(endpoint);
    impl_->acceptor.listen();
  } catch (const boost::system::system_error& error) {
    throw std::runtime_error("cannot listen on " + address_text + ": " + error.code().message());
  }
  impl_->accept();
}

JsonRpcServer::~JsonRpcServer() { stop(); }

std::uint16_t JsonRpcServer::port() const { return impl_->acceptor.local_endpoint().port(); }

std::size_t JsonRpcServer::client_count() const { return impl_->connections.size(); }

void JsonRpcServer::broadcast(const std::string& method, const Json& params) {
  const std::string message = make_notification(method, params);
  // Copy: send() may drop a slow client, which erases it from the map.
  auto connections = impl_->connections;
  for (auto& [id, connection] : connections) connection->send(message);
}

void JsonRpcServer::stop() {
  if (impl_->stopped) return;
  impl_->stopped = true;
  boost::system::error_code ignored;
  impl_->acceptor.close(ignored);
  auto connections = impl_->connections;
  for (auto& [id, connection] : connections) connection->close();
  impl_->connections.clear();
}

}  // namespace scancell::api
