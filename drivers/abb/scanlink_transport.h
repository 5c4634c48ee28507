#pragma once
// The transport under the scanlink client (ScanlinkConnection, AbbRobot): how a byte stream to one of the
// controller's two ports is opened. Everything above it — framing with the one codec (scanlink_protocol.h),
// sequence matching, the reader thread, reconnects, the clock mapping — is the same whatever the transport.
// Two implementations: TcpScanlinkTransport (TCP to the RAPID server modules on the controller) and the
// simulators' in-memory pipe (an AF_UNIX socket pair whose other end the simulated controller serves, the
// same session code that serves its TCP ports), so the "simulated" robot is this driver.

#include <cstdint>
#include <string>

#include "drivers/host_clock.h"

namespace scancell::drivers::abb {

enum class ScanlinkPort {
  command,  // INFO, STATUS, GET_POSE, CLOCK, moves, MOTION_DONE
  stream,   // STOP and the pose stream
};

class ScanlinkTransport {
 public:
  virtual ~ScanlinkTransport() = default;
  // Names the port in errors: "command port 5000".
  virtual std::string label(ScanlinkPort port) const = 0;
  // A connected, blocking stream socket to `port`; the caller owns the descriptor. Throws
  // DeviceError(link_lost) when refused or unreachable, DeviceError(timeout) at the deadline; `device` names
  // the device in them.
  virtual int open(ScanlinkPort port, const std::string& device, Deadline deadline) = 0;
};

class TcpScanlinkTransport final : public ScanlinkTransport {
 public:
  TcpScanlinkTransport(std::string host, std::uint16_t command_port, std::uint16_t stream_port);
  std::string label(ScanlinkPort port) const override;
  int open(ScanlinkPort port, const std::string& device, Deadline deadline) override;

 private:
  std::string host_;
  std::uint16_t command_port_;
  std::uint16_t stream_port_;
};

}  // namespace scancell::drivers::abb
