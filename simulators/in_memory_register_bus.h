#pragma once
// The in-memory transport of drivers/modbus' ModbusAxis: requests go straight onto a SimulatedAxis' holding
// registers, through an InProcessLink that carries the link's faults (a drop, a link that is down, delayed,
// missing and malformed replies: for a malformed one the bus returns what LibmodbusBus makes of the same
// bytes from the TCP server, corrupt_reply.h). So the simulated turntable and stage (driver "simulated") are the real
// Modbus driver, its request policy, move supervision and alarm handling included, with only the wire replaced.
//
// Time: the drive runs on the cell's world clock, which runs by itself (scaled wall time); a request reads or
// writes the drive at the world time it arrives, as the TCP server does. drive_time_scale() is the world
// clock's time scale, so the driver gives a move the ramp time in host seconds that it takes.

#include <cstdint>
#include <memory>
#include <string>

#include "drivers/modbus/register_bus.h"
#include "simulators/simulated_axis.h"
#include "simulators/world_clock.h"

namespace scancell::simulators {

class InProcessLink;

class InMemoryRegisterBus final : public drivers::modbus::RegisterBus {
 public:
  // `owner` keeps `drive`, `clock` and `link` alive as long as the bus (the InProcessCell that has them).
  InMemoryRegisterBus(SimulatedAxis& drive, const WorldClock& clock, InProcessLink& link,
                      std::shared_ptr<const void> owner);

  std::string where() const override;
  drivers::modbus::BusResult open(int unit_id, drivers::Deadline deadline) override;
  void close() override { open_ = false; }
  bool is_open() const override { return open_; }
  drivers::modbus::BusResult read_registers(int address, int count, std::uint16_t* words,
                                            std::chrono::nanoseconds timeout) override;
  drivers::modbus::BusResult write_register(int address, std::uint16_t value,
                                            std::chrono::nanoseconds timeout) override;
  drivers::modbus::BusResult write_registers(int address, int count, const std::uint16_t* words,
                                             std::chrono::nanoseconds timeout) override;
  // A request here is answered within its call or not at all: no reply can come late, nothing is buffered.
  void discard_late_replies() override {}
  void flush() override {}
  double drive_time_scale() const override { return clock_.time_scale(); }

 private:
  // Carries one request over the link (its faults); ok when the drive may now be read or written.
  drivers::modbus::BusResult transact(std::chrono::nanoseconds timeout);
  static drivers::modbus::BusResult answer(int exception_code);
  // The reply to a request the drive carried out with `exception_code`: the exception, or a malformed reply
  // if the link has one due, or ok. `single_write`: an FC06, whose cut echo libmodbus waits out.
  drivers::modbus::BusResult reply(int exception_code, bool single_write, std::chrono::nanoseconds timeout);

  std::shared_ptr<const void> owner_;
  SimulatedAxis& drive_;
  const WorldClock& clock_;
  InProcessLink& link_;
  bool open_ = false;
  std::uint64_t generation_ = 0;
};

}  // namespace scancell::simulators
