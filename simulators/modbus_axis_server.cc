#include "simulators/modbus_axis_server.h"

#include <modbus/modbus.h>
#include <netinet/in.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>
#include <vector>

namespace scancell::simulators {

namespace {

// How often the server thread wakes to see whether it should stop or drop its links.
constexpr int kSelectTimeoutMs = 20;
// The longest a client may take to send the rest of a request once it started one.
constexpr int kIndicationTimeoutMs = 1000;

std::uint16_t be16(const std::uint8_t* bytes) { return static_cast<std::uint16_t>((bytes[0] << 8) | bytes[1]); }

}  // namespace

void ModbusAxisServerOptions::Check() const {
  if (address.empty()) throw std::invalid_argument("modbus server: address is empty");
  if (unit_id < 0 || unit_id > 247) throw std::invalid_argument("modbus server: unit_id must be in 0..247");
}

struct ModbusAxisServer::Impl {
  Impl(SimulatedAxis& simulated_axis, const WorldClock& world_clock, const ModbusAxisServerOptions& server_options)
      : axis(simulated_axis), clock(world_clock), options(server_options) {}
  ~Impl() {
    if (mapping) modbus_mapping_free(mapping);
    if (context) modbus_free(context);
    if (listen_fd >= 0) ::close(listen_fd);
  }

  void run();
  void serve(int fd);
  // Carries the request out on the axis; returns 0 or the exception code to answer with.
  int execute(const std::uint8_t* request, int length);
  void close_clients();
  // The next malformed reply due, if any (and counts it).
  std::optional<CorruptReply> take_corruption();
  // Writes the reply to `request` (which execute() carried out), malformed as `kind` says.
  void send_corrupt_reply(int fd, const std::uint8_t* request, CorruptReply kind);

  SimulatedAxis& axis;
  const WorldClock& clock;
  ModbusAxisServerOptions options;
  modbus_t* context = nullptr;
  modbus_mapping_t* mapping = nullptr;
  int listen_fd = -1;
  std::uint16_t bound_port = 0;
  std::vector<int> clients;
  std::thread thread;
  std::atomic<bool> stopping{false};
  std::atomic<bool> drop_requested{false};
  std::atomic<bool> link_down{false};
  std::atomic<int> exception_code{0};
  std::atomic<int> exceptions_left{0};
  std::atomic<double> reply_delay_ms{0.0};
  std::atomic<int> replies_to_drop{0};
  // The count and the kind change together.
  std::mutex corrupt_mutex;
  int replies_to_corrupt = 0;
  CorruptReply corrupt_kind = CorruptReply::transaction_id;
};

void ModbusAxisServer::Impl::close_clients() {
  for (int fd : clients) ::close(fd);
  clients.clear();
}

int ModbusAxisServer::Impl::execute(const std::uint8_t* request, int length) {
  const int header = modbus_get_header_length(context);
  if (length < header + 5) return kModbusIllegalDataValue;
  const std::uint8_t function = request[header];
  const std::uint16_t address = be16(request + header + 1);
  const double now = clock.now_s();
  switch (function) {
    case 0x03:
    case 0x04: {
      const std::uint16_t count = be16(request + header + 3);
      if (count > MODBUS_MAX_READ_REGISTERS) return kModbusIllegalDataValue;
      return axis.read_registers(
          address, count, (function == 0x03 ? mapping->tab_registers : mapping->tab_input_registers) + address, now);
    }
    case 0x06:
      return axis.write_register(address, be16(request + header + 3), now);
    case 0x10: {
      const std::uint16_t count = be16(request + header + 3);
      if (count == 0 || count > MODBUS_MAX_WRITE_REGISTERS || length < header + 6 + 2 * count) {
        return kModbusIllegalDataValue;
      }
      std::vector<std::uint16_t> words(count);
      for (int i = 0; i < count; ++i) words[i] = be16(request + header + 6 + 2 * i);
      return axis.write_registers(address, count, words.data(), now);
    }
    default:
      return kModbusIllegalFunction;
  }
}

std::optional<CorruptReply> ModbusAxisServer::Impl::take_corruption() {
  std::lock_guard lock(corrupt_mutex);
  if (replies_to_corrupt <= 0) return std::nullopt;
  --replies_to_corrupt;
  return corrupt_kind;
}

void ModbusAxisServer::Impl::send_corrupt_reply(int fd, const std::uint8_t* request, CorruptReply kind) {
  const int header = modbus_get_header_length(context);  // the MBAP header: 7 bytes
  const std::uint8_t function = request[header];
  const std::uint16_t address = be16(request + header + 1);
  // Reads and FC16: the quantity of registers; FC06: the value written.
  const std::uint16_t quantity_or_value = be16(request + header + 3);
  auto push16 = [](std::vector<std::uint8_t>& bytes, std::uint16_t value) {
    bytes.push_back(static_cast<std::uint8_t>(value >> 8));
    bytes.push_back(static_cast<std::uint8_t>(value & 0xFF));
  };
  // The PDU a correct reply has (execute() answered only these function codes without an exception).
  std::vector<std::uint8_t> pdu{function};
  switch (function) {
    case 0x03:
    case 0x04: {
      // byte_count: one register fewer than asked, the byte count saying so.
      const int registers = kind == CorruptReply::byte_count ? std::max(0, quantity_or_value - 1) : quantity_or_value;
      pdu.push_back(static_cast<std::uint8_t>(2 * registers));
      const std::uint16_t* table = function == 0x03 ? mapping->tab_registers : mapping->tab_input_registers;
      for (int i = 0; i < registers; ++i) push16(pdu, table[address + i]);
      break;
    }
    case 0x06:
      push16(pdu, address);
      // byte_count: FC06 has no count; its echo is cut after the address.
      if (kind != CorruptReply::byte_count) push16(pdu, quantity_or_value);
      break;
    case 0x10:
      push16(pdu, address);
      push16(pdu,
             kind == CorruptReply::byte_count ? static_cast<std::uint16_t>(quantity_or_value - 1) : quantity_or_value);
      break;
    default:
      return;
  }
  if (kind == CorruptReply::function_code) {
    // The sibling of the same shape, so the reply is framed exactly and only its function code is wrong.
    static constexpr std::uint8_t kSibling[0x11] = {0, 0, 0, 0x04, 0x03, 0, 0x10, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x06};
    pdu[0] = kSibling[function];
  }
  std::vector<std::uint8_t> adu;
  std::uint16_t transaction = be16(request);
  if (kind == CorruptReply::transaction_id) ++transaction;
  push16(adu, transaction);
  push16(adu, 0);                       // protocol id
  std::size_t length = pdu.size() + 1;  // the unit id and the PDU
  if (kind == CorruptReply::mbap_length) length += 2;
  push16(adu, static_cast<std::uint16_t>(length));
  adu.push_back(request[header - 1]);  // the unit id
  std::size_t pdu_bytes_sent = pdu.size();
  if (kind == CorruptReply::truncated_then_close) pdu_bytes_sent = std::max<std::size_t>(2, pdu.size() / 2);
  adu.insert(adu.end(), pdu.begin(), pdu.begin() + static_cast<std::ptrdiff_t>(pdu_bytes_sent));
  (void)::send(fd, adu.data(), adu.size(), MSG_NOSIGNAL);
  if (kind == CorruptReply::truncated_then_close) {
    ::close(fd);
    std::erase(clients, fd);
  }
}

void ModbusAxisServer::Impl::serve(int fd) {
  std::uint8_t request[MODBUS_TCP_MAX_ADU_LENGTH];
  modbus_set_socket(context, fd);
  const int length = modbus_receive(context, request);
  if (length < 0) {
    // The peer closed, or a broken frame: drop this client.
    ::close(fd);
    std::erase(clients, fd);
    return;
  }
  if (length == 0) return;  // a request for another unit id: ignored
  const int header = modbus_get_header_length(context);
  const int unit = request[header - 1];
  if (unit != options.unit_id && unit != 0xFF) return;

  int to_drop = replies_to_drop.load();
  while (to_drop > 0 && !replies_to_drop.compare_exchange_weak(to_drop, to_drop - 1)) {
  }
  if (to_drop > 0) return;
  const double delay_ms = reply_delay_ms.load();
  if (delay_ms > 0.0) std::this_thread::sleep_for(std::chrono::microseconds(static_cast<long long>(delay_ms * 1000)));

  int left = exceptions_left.load();
  while (left > 0 && !exceptions_left.compare_exchange_weak(left, left - 1)) {
  }
  if (left > 0) {
    modbus_reply_exception(context, request, static_cast<unsigned>(exception_code.load()));
    return;
  }
  const int problem = execute(request, length);
  if (problem != 0) {
    modbus_reply_exception(context, request, static_cast<unsigned>(problem));
    return;
  }
  if (const std::optional<CorruptReply> corrupt = take_corruption()) {
    send_corrupt_reply(fd, request, *corrupt);
    return;
  }
  // The reply for writes echoes the request; for reads it comes from the mapping just filled.
  modbus_reply(context, request, length, mapping);
}

void ModbusAxisServer::Impl::run() {
  while (!stopping.load()) {
    if (drop_requested.exchange(false)) close_clients();
    fd_set readable;
    FD_ZERO(&readable);
    FD_SET(listen_fd, &readable);
    int highest = listen_fd;
    for (int fd : clients) {
      FD_SET(fd, &readable);
      highest = std::max(highest, fd);
    }
    timeval timeout{0, kSelectTimeoutMs * 1000};
    const int ready = ::select(highest + 1, &readable, nullptr, nullptr, &timeout);
    if (ready < 0) {
      if (errno == EINTR) continue;
      break;
    }
    if (ready == 0) continue;
    if (FD_ISSET(listen_fd, &readable)) {
      const int fd = ::accept(listen_fd, nullptr, nullptr);
      if (fd >= 0) {
        if (link_down.load())
          ::close(fd);
        else
          clients.push_back(fd);
      }
    }
    const std::vector<int> snapshot = clients;
    for (int fd : snapshot) {
      if (FD_ISSET(fd, &readable)) serve(fd);
    }
  }
  close_clients();
}

ModbusAxisServer::ModbusAxisServer(SimulatedAxis& axis, const WorldClock& clock, const ModbusAxisServerOptions& options)
    : impl_(std::make_unique<Impl>(axis, clock, options)) {
  options.Check();
  impl_->context = modbus_new_tcp(options.address.c_str(), options.port);
  if (impl_->context == nullptr) throw std::runtime_error("modbus server: cannot create a TCP context");
  modbus_set_indication_timeout(impl_->context, 0, kIndicationTimeoutMs * 1000);
  impl_->mapping = modbus_mapping_new(0, 0, 0x10000, 0x10000);
  if (impl_->mapping == nullptr) throw std::runtime_error("modbus server: cannot allocate the register map");
  impl_->listen_fd = modbus_tcp_listen(impl_->context, 8);
  if (impl_->listen_fd < 0) {
    throw std::runtime_error("modbus server: cannot listen on " + options.address + ":" + std::to_string(options.port) +
                             ": " + modbus_strerror(errno));
  }
  sockaddr_in bound{};
  socklen_t size = sizeof bound;
  ::getsockname(impl_->listen_fd, reinterpret_cast<sockaddr*>(&bound), &size);
  impl_->bound_port = ntohs(bound.sin_port);
  impl_->thread = std::thread([impl = impl_.get()] { impl->run(); });
}

ModbusAxisServer::~ModbusAxisServer() { stop(); }

std::uint16_t ModbusAxisServer::port() const { return impl_->bound_port; }

void ModbusAxisServer::stop() {
  impl_->stopping = true;
  if (impl_->thread.joinable()) impl_->thread.join();
}

void ModbusAxisServer::fail_next_requests(int code, int count) {
  impl_->exception_code = code;
  impl_->exceptions_left = std::max(0, count);
}

void ModbusAxisServer::set_reply_delay_ms(double delay_ms) { impl_->reply_delay_ms = std::max(0.0, delay_ms); }

void ModbusAxisServer::drop_next_replies(int count) { impl_->replies_to_drop = std::max(0, count); }

void ModbusAxisServer::corrupt_next_replies(int count, CorruptReply kind) {
  std::lock_guard lock(impl_->corrupt_mutex);
  impl_->replies_to_corrupt = std::max(0, count);
  impl_->corrupt_kind = kind;
}

void ModbusAxisServer::drop_links() { impl_->drop_requested = true; }

void ModbusAxisServer::set_link_down(bool down) {
  impl_->link_down = down;
  if (down) drop_links();
}

}  // namespace scancell::simulators
