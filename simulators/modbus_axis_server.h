#pragma once
// A Modbus TCP server (libmodbus) in front of one SimulatedAxis: function codes 03 (and 04), 06 and 16 on
// the drive's holding registers, unit id 1 by default, any number of clients, on its own thread. Faults:
// exceptions, delayed, missing and malformed replies, dropped links, a link that refuses service (the drive's
// alarm is set on the axis itself).

#include <cstdint>
#include <memory>
#include <string>

#include "simulators/corrupt_reply.h"
#include "simulators/simulated_axis.h"
#include "simulators/world_clock.h"

namespace scancell::simulators {

struct ModbusAxisServerOptions {
  std::string address = "127.0.0.1";
  // Modbus TCP's own port 502 needs root; the simulator's defaults are 1502 (turntable) and 1503 (stage).
  // 0 = any free port.
  std::uint16_t port = 1502;
  // Requests for another unit id get no reply, as on a serial bus behind a gateway.
  int unit_id = 1;
  void Check() const;
};

class ModbusAxisServer {
 public:
  // Binds and starts serving; throws std::runtime_error naming the port when the bind fails.
  ModbusAxisServer(SimulatedAxis& axis, const WorldClock& clock, const ModbusAxisServerOptions& options);
  ~ModbusAxisServer();
  ModbusAxisServer(const ModbusAxisServer&) = delete;
  ModbusAxisServer& operator=(const ModbusAxisServer&) = delete;

  std::uint16_t port() const;
  void stop();

  // Faults, live (thread-safe):
  // the next `count` requests are answered with Modbus exception `code` (e.g. 0x06 busy, 0x04 failure).
  void fail_next_requests(int code, int count);
  // every reply waits this long (wall milliseconds).
  void set_reply_delay_ms(double delay_ms);
  // the next `count` requests get no reply at all.
  void drop_next_replies(int count);
  // the next `count` requests that would be answered normally are carried out on the drive (a write is
  // done) and answered with a reply malformed as `kind` says (corrupt_reply.h), written byte by byte by the
  // server; exceptions are still sent as they are. A later call replaces the count and the kind; 0 ends it.
  void corrupt_next_replies(int count, CorruptReply kind);
  // closes every client connection now.
  void drop_links();
  // while down, new connections are accepted and closed at once.
  void set_link_down(bool down);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace scancell::simulators
