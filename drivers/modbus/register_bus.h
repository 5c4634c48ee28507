#pragma once
// The transport under ModbusAxis: a bus of 16-bit holding registers of one drive (unit), request by request.
// Two implementations: LibmodbusBus (libmodbus, TCP or RTU, the hardware path) and the simulators' in-memory
// bus straight onto a simulated drive's registers. ModbusAxis owns the request policy (retries, busy
// retries, reopening a broken link) and the profile; a bus only carries one request and says what became of
// it, so the policy is written once for both.
//
// Not thread-safe: ModbusAxis holds its link mutex around every call.

#include <chrono>
#include <cstdint>
#include <string>

#include "drivers/host_clock.h"

namespace scancell::drivers::modbus {

// What became of one request (or of opening the link).
enum class BusOutcome {
  ok,
  exception,  // the drive answered with a Modbus exception (BusResult::exception_code)
  timeout,    // no reply within the request's timeout
  corrupt,    // a reply that does not parse (bad CRC, wrong unit, wrong length)
  link_lost,  // the link broke, is not open, or could not be opened
};

struct BusResult {
  BusOutcome outcome = BusOutcome::ok;
  int exception_code = 0;  // 1..11 for BusOutcome::exception
  std::string message;     // for people: "Connection refused", "the link is down"
  bool ok() const { return outcome == BusOutcome::ok; }
};

class RegisterBus {
 public:
  virtual ~RegisterBus() = default;

  // Where the drive is, for messages: "127.0.0.1:1502", "/dev/ttyUSB0", "in-memory turntable drive".
  virtual std::string where() const = 0;

  // Opens the link to the drive at `unit_id` within the deadline (closing a previous one first).
  virtual BusResult open(int unit_id, Deadline deadline) = 0;
  virtual void close() = 0;
  virtual bool is_open() const = 0;

  // FC03: `count` registers from `address` into `words`.
  virtual BusResult read_registers(int address, int count, std::uint16_t* words, std::chrono::nanoseconds timeout) = 0;
  // FC06: one register.
  virtual BusResult write_register(int address, std::uint16_t value, std::chrono::nanoseconds timeout) = 0;
  // FC16: `count` registers from `address` in one request (a 32-bit value's two halves together).
  virtual BusResult write_registers(int address, int count, const std::uint16_t* words,
                                    std::chrono::nanoseconds timeout) = 0;

  // After a timeout: a late reply must not be taken for the next request's.
  virtual void discard_late_replies() = 0;
  // After a corrupt reply: drop whatever has arrived.
  virtual void flush() = 0;

  // Drive seconds per host second. A hardware drive runs on the host's time (1); a simulated drive may run on
  // a world clock that is faster (a time scale of 4 for a quick test) or slower. ModbusAxis gives a move its
  // ramp time in the drive's seconds, converted with this.
  virtual double drive_time_scale() const { return 1.0; }
};

}  // namespace scancell::drivers::modbus
