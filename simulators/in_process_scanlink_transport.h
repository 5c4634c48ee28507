#pragma once
// The in-memory transport of drivers/abb's AbbRobot: each port is an in-process pipe (an AF_UNIX socket pair)
// whose other end the simulated controller (AbbLinkServer, not listening on TCP) serves with the very session
// code that serves its TCP ports. So the simulated robot (driver "simulated") is the real scanlink client —
// its codec, sequence matching, reconnects and clock mapping — and the link faults are the controller's own
// (dropped links, a link that is down, delayed and missing replies).

#include <memory>
#include <string>

#include "drivers/abb/scanlink_transport.h"
#include "simulators/abb_link_server.h"

namespace scancell::simulators {

class InProcessScanlinkTransport final : public drivers::abb::ScanlinkTransport {
 public:
  // `owner` keeps `controller` alive as long as the transport (the InProcessCell that has it).
  InProcessScanlinkTransport(AbbLinkServer& controller, std::shared_ptr<const void> owner)
      : owner_(std::move(owner)), controller_(controller) {}

  std::string label(drivers::abb::ScanlinkPort port) const override;
  int open(drivers::abb::ScanlinkPort port, const std::string& device, drivers::Deadline deadline) override;

 private:
  std::shared_ptr<const void> owner_;
  AbbLinkServer& controller_;
};

}  // namespace scancell::simulators
