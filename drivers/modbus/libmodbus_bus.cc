#include "drivers/modbus/libmodbus_bus.h"

#include <modbus.h>

#include <algorithm>
#include <cerrno>
#include <cmath>

namespace scancell::drivers::modbus {
namespace {

void set_response_timeout(modbus_t* context, double timeout_s) {
  modbus_set_response_timeout(context, static_cast<std::uint32_t>(timeout_s),
                              static_cast<std::uint32_t>((timeout_s - std::floor(timeout_s)) * 1e6));
}

}  // namespace

LibmodbusBus::LibmodbusBus(LibmodbusBusOptions options) : options_(std::move(options)) {}

LibmodbusBus::~LibmodbusBus() { close(); }

std::string LibmodbusBus::where() const {
  return options_.transport == "tcp" ? options_.host + ":" + std::to_string(options_.port) : options_.device;
}

BusResult LibmodbusBus::open(int unit_id, Deadline deadline) {
  close();
  modbus_t* context = options_.transport == "tcp"
                          ? modbus_new_tcp_pi(options_.host.c_str(), std::to_string(options_.port).c_str())
                          : modbus_new_rtu(options_.device.c_str(), options_.baud, options_.parity, options_.data_bits,
                                           options_.stop_bits);
  if (!context) {
    return {BusOutcome::link_lost, 0, std::string("cannot create the Modbus context: ") + modbus_strerror(errno)};
  }
  modbus_set_error_recovery(context, MODBUS_ERROR_RECOVERY_NONE);
  // No byte timeout: the whole reply must come within the request's response timeout. libmodbus' default
  // (0.5 s between two parts of a reply) is waited out in full for a reply cut short, whatever the response
  // timeout says, so a 100-ms request could take 0.6 s (tests/drivers/modbus_axis_simulator_test.cc,
  // CutReplyIsWaitedOutForTheResponseTimeoutOnly). With it off, libmodbus keeps one timeval for the whole
  // reply, which Linux' select() counts down. An RTU frame of this driver is at most 9 bytes (< 10 ms at
  // 9600 baud), far inside any response timeout.
  modbus_set_byte_timeout(context, 0, 0);
  modbus_set_slave(context, unit_id);
  // libmodbus' TCP connect waits up to the response timeout: give it what is left of the deadline.
  set_response_timeout(context, std::clamp(seconds_until(deadline), 0.001, 10.0));
  if (modbus_connect(context) != 0) {
    const std::string why = modbus_strerror(errno);
    modbus_free(context);
    return {BusOutcome::link_lost, 0, "cannot open " + where() + ": " + why};
  }
  context_ = context;
  return {};
}

void LibmodbusBus::close() {
  if (context_) {
    modbus_close(context_);
    modbus_free(context_);
  }
  context_ = nullptr;
}

template <typename Call>
BusResult LibmodbusBus::run(std::chrono::nanoseconds timeout, Call&& call) {
  if (!context_) return {BusOutcome::link_lost, 0, "the link is not open"};
  set_response_timeout(context_, std::clamp(std::chrono::duration<double>(timeout).count(), 0.001, 60.0));
  if (call(context_) >= 0) return {};
  const int error = errno;
  if (error > MODBUS_ENOBASE && error <= MODBUS_ENOBASE + 11) {
    return {BusOutcome::exception, error - MODBUS_ENOBASE, modbus_strerror(error)};
  }
  if (error == ETIMEDOUT) return {BusOutcome::timeout, 0, modbus_strerror(error)};
  if (error == EMBBADCRC || error == EMBBADDATA || error == EMBBADSLAVE || error == EMBBADEXC) {
    return {BusOutcome::corrupt, 0, modbus_strerror(error)};
  }
  return {BusOutcome::link_lost, 0, modbus_strerror(error)};
}

BusResult LibmodbusBus::read_registers(int address, int count, std::uint16_t* words, std::chrono::nanoseconds timeout) {
  return run(timeout, [&](modbus_t* context) { return modbus_read_registers(context, address, count, words); });
}

BusResult LibmodbusBus::write_register(int address, std::uint16_t value, std::chrono::nanoseconds timeout) {
  return run(timeout, [&](modbus_t* context) { return modbus_write_register(context, address, value); });
}

BusResult LibmodbusBus::write_registers(int address, int count, const std::uint16_t* words,
                                        std::chrono::nanoseconds timeout) {
  return run(timeout, [&](modbus_t* context) { return modbus_write_registers(context, address, count, words); });
}

void LibmodbusBus::discard_late_replies() {
  // On TCP a fresh connection cannot carry a late reply (a flush now would not catch one still on its way);
  // on RTU flush what has come.
  if (options_.transport == "tcp") {
    close();
  } else if (context_) {
    modbus_flush(context_);
  }
}

void LibmodbusBus::flush() {
  if (context_) modbus_flush(context_);
}

}  // namespace scancell::drivers::modbus
