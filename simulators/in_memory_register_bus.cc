#include "simulators/in_memory_register_bus.h"

#include <algorithm>
#include <optional>
#include <vector>

#include "drivers/device_error.h"
#include "simulators/in_process_link.h"

namespace scancell::simulators {

using drivers::modbus::BusOutcome;
using drivers::modbus::BusResult;

InMemoryRegisterBus::InMemoryRegisterBus(SimulatedAxis& drive, const WorldClock& clock, InProcessLink& link,
                                         std::shared_ptr<const void> owner)
    : owner_(std::move(owner)), drive_(drive), clock_(clock), link_(link) {}

std::string InMemoryRegisterBus::where() const { return "the in-memory " + link_.device() + " drive"; }

BusResult InMemoryRegisterBus::open(int unit_id, drivers::Deadline deadline) {
  open_ = false;
  // The simulated drive answers every unit id, as a drive alone on its TCP link does.
  (void)unit_id;
  try {
    generation_ = link_.open(deadline, "open");
  } catch (const drivers::DeviceError& error) {
    return {BusOutcome::link_lost, 0,
            error.kind() == drivers::DeviceErrorKind::link_lost
                ? "cannot open " + where() + ": connection refused (the link is down)"
                : "cannot open " + where() + ": no reply"};
  }
  open_ = true;
  return {};
}

BusResult InMemoryRegisterBus::transact(std::chrono::nanoseconds timeout) {
  if (!open_) return {BusOutcome::link_lost, 0, "the link is not open"};
  try {
    link_.request(generation_, "request", drivers::HostClock::now() + timeout);
  } catch (const drivers::DeviceError& error) {
    if (error.kind() == drivers::DeviceErrorKind::link_lost) {
      open_ = false;
      return {BusOutcome::link_lost, 0, "the link dropped"};
    }
    return {BusOutcome::timeout, 0, "Connection timed out"};
  }
  return {};
}

BusResult InMemoryRegisterBus::answer(int exception_code) {
  if (exception_code == 0) return {};
  return {BusOutcome::exception, exception_code, "Modbus exception " + std::to_string(exception_code)};
}

BusResult InMemoryRegisterBus::reply(int exception_code, bool single_write, std::chrono::nanoseconds timeout) {
  if (exception_code != 0) return answer(exception_code);  // exceptions come as they are, as from the server
  const std::optional<CorruptReply> malformed = link_.take_corrupt_reply();
  if (!malformed) return {};
  switch (*malformed) {
    case CorruptReply::transaction_id:
    case CorruptReply::function_code:
      return {BusOutcome::corrupt, 0, "Invalid data"};  // libmodbus' EMBBADDATA
    case CorruptReply::byte_count:
      if (!single_write) return {BusOutcome::corrupt, 0, "Invalid data"};
      // The cut FC06 echo: libmodbus waits for the rest until the response timeout.
      if (!link_.sleep_until(generation_, drivers::HostClock::now() + timeout)) {
        open_ = false;
        return {BusOutcome::link_lost, 0, "the link dropped"};
      }
      return {BusOutcome::timeout, 0, "Connection timed out"};
    case CorruptReply::truncated_then_close:
      open_ = false;  // the drive closed the connection: reopened at the next request
      return {BusOutcome::link_lost, 0, "Connection reset by peer"};
    case CorruptReply::mbap_length:
      return {};  // libmodbus does not look at the MBAP length: the reply is taken, its values right
  }
  return {};
}

BusResult InMemoryRegisterBus::read_registers(int address, int count, std::uint16_t* words,
                                              std::chrono::nanoseconds timeout) {
  if (BusResult carried = transact(timeout); !carried.ok()) return carried;
  if (address < 0 || address > 0xFFFF) return answer(kModbusIllegalDataAddress);
  // Into the caller's words only when the reply is good, as libmodbus does.
  std::vector<std::uint16_t> read(static_cast<std::size_t>(std::max(count, 0)));
  BusResult result = reply(
      drive_.read_registers(static_cast<std::uint16_t>(address), count, read.data(), clock_.now_s()), false, timeout);
  if (result.ok()) std::copy(read.begin(), read.end(), words);
  return result;
}

BusResult InMemoryRegisterBus::write_register(int address, std::uint16_t value, std::chrono::nanoseconds timeout) {
  if (BusResult carried = transact(timeout); !carried.ok()) return carried;
  if (address < 0 || address > 0xFFFF) return answer(kModbusIllegalDataAddress);
  // The drive carries a write out whatever becomes of its reply.
  return reply(drive_.write_register(static_cast<std::uint16_t>(address), value, clock_.now_s()), true, timeout);
}

BusResult InMemoryRegisterBus::write_registers(int address, int count, const std::uint16_t* words,
                                               std::chrono::nanoseconds timeout) {
  if (BusResult carried = transact(timeout); !carried.ok()) return carried;
  if (address < 0 || address > 0xFFFF) return answer(kModbusIllegalDataAddress);
  return reply(drive_.write_registers(static_cast<std::uint16_t>(address), count, words, clock_.now_s()), false,
               timeout);
}

}  // namespace scancell::simulators
