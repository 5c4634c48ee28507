#pragma once
// The hardware transport of ModbusAxis: libmodbus, Modbus TCP or RTU (modbus-axis.md). libmodbus is kept
// out of this header. Its own error recovery stays off: with MODBUS_ERROR_RECOVERY_LINK it spends twice the
// response timeout on a timeout and flushes late replies on its own schedule; ModbusAxis' request policy
// decides instead.

#include <cstdint>
#include <string>

#include "drivers/modbus/register_bus.h"

struct _modbus;  // libmodbus' modbus_t

namespace scancell::drivers::modbus {

struct LibmodbusBusOptions {
  std::string transport = "tcp";  // "tcp" or "rtu"
  std::string host;               // tcp
  std::uint16_t port = 502;       // tcp
  std::string device;             // rtu
  int baud = 115200;              // rtu
  char parity = 'N';              // rtu
  int data_bits = 8;              // rtu
  int stop_bits = 1;              // rtu
};

class LibmodbusBus final : public RegisterBus {
 public:
  explicit LibmodbusBus(LibmodbusBusOptions options);
  ~LibmodbusBus() override;
  LibmodbusBus(const LibmodbusBus&) = delete;
  LibmodbusBus& operator=(const LibmodbusBus&) = delete;

  std::string where() const override;
  BusResult open(int unit_id, Deadline deadline) override;
  void close() override;
  bool is_open() const override { return context_ != nullptr; }
  BusResult read_registers(int address, int count, std::uint16_t* words, std::chrono::nanoseconds timeout) override;
  BusResult write_register(int address, std::uint16_t value, std::chrono::nanoseconds timeout) override;
  BusResult write_registers(int address, int count, const std::uint16_t* words,
                            std::chrono::nanoseconds timeout) override;
  void discard_late_replies() override;
  void flush() override;

 private:
  // Sets the response timeout, runs `call` (libmodbus' result, -1 on error) and classifies errno.
  template <typename Call>
  BusResult run(std::chrono::nanoseconds timeout, Call&& call);

  LibmodbusBusOptions options_;
  _modbus* context_ = nullptr;
};

}  // namespace scancell::drivers::modbus
