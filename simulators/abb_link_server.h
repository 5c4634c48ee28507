#pragma once
// The simulated IRC5 controller's side of the ABB link (abb-link.md): the command port (motion task) and the
// stream port (background task) on loopback, served by one io_context thread, with the SimulatedRobot behind
// them. The same sessions serve in-process pipes (open_pipe()): the "simulated" robot is drivers/abb's
// AbbRobot over such a pipe, so both transports meet one simulated controller. Faults: dropped links, a link that
// refuses service, delayed and missing replies; robot-side faults (unreachable targets, motors off, controller errors)
// are set on the robot.

#include <cstdint>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "drivers/abb/scanlink_transport.h"
#include "simulators/simulated_robot.h"
#include "simulators/world_clock.h"

namespace scancell::simulators {

struct AbbLinkServerOptions {
  // Whether to listen on the TCP ports at all (false: in-process pipes only, open_pipe()).
  bool listen = true;
  // Address to listen on; loopback unless told otherwise.
  std::string address = "127.0.0.1";
  // Command port (abb-link.md: 5000) and stream port (5001); 0 = any free port.
  std::uint16_t command_port = 5000;
  std::uint16_t stream_port = 5001;
  // The `module=` field of the INFO reply.
  std::string module = "scanlink-sim 1";
  // The RAPID server's link deadline (SL_LINK_TIMEOUT_S of drivers/abb/rapid/ScanLinkCommon.sys): a
  // connection on which no frame arrives for this many wall seconds is taken for dead: a running move is
  // stopped as for a dropped link and the connection closed. The client keeps it alive with a PING on an
  // idle port (drivers/abb sends one every 0.5 s). 0: off.
  double link_timeout_s = 2.0;
  // Throws std::invalid_argument when a field is unusable.
  void Check() const;
};

class AbbLinkServer {
 public:
  // Binds both ports (when `listen`) and starts serving on its own thread. Throws std::runtime_error naming the port
  // when a bind fails, std::invalid_argument for a manual clock (the stream needs a clock that runs).
  AbbLinkServer(SimulatedRobot& robot, const WorldClock& clock, const AbbLinkServerOptions& options);
  ~AbbLinkServer();
  AbbLinkServer(const AbbLinkServer&) = delete;
  AbbLinkServer& operator=(const AbbLinkServer&) = delete;

  // The bound TCP ports (0 when not listening).
  std::uint16_t command_port() const;
  std::uint16_t stream_port() const;
  // A new client connection on `port` without TCP: one end of an AF_UNIX socket pair, returned (the caller
  // owns the descriptor), whose other end this controller serves as it serves an accepted connection (the
  // reply faults and drop_links() included; while the link is down it is closed at once, as an accepted one
  // is). Throws std::runtime_error when no socket pair can be made.
  int open_pipe(drivers::abb::ScanlinkPort port);
  // Closes both connections and stops the thread (also done by the destructor).
  void stop();

  // Faults, live (thread-safe):
  // closes both connections now, as a broken cable would (the robot stops its move, no MOTION_DONE).
  void drop_links();
  // while down, every new connection is accepted and closed at once (a controller that is off the net).
  void set_link_down(bool down);
  // every reply waits this long (wall milliseconds) before it is sent; 0 = none.
  void set_reply_delay_ms(double delay_ms);
  // the next `count` replies are never sent (the request is still carried out).
  void drop_next_replies(int count);
  // the controller restarts: both connections drop, a move in progress ends without MOTION_DONE, and the
  // controller clock starts again with `clock_offset_s` (SimulatedRobot::restart).
  void restart_controller(double clock_offset_s);
  // while set, nothing that arrives is answered and the connections stay open (a half-open link: a cable
  // pulled between switch and controller, no FIN or RST); the link deadline (link_timeout_s) still runs.
  void set_silent(bool silent);

  struct Impl;  // defined in abb_link_server.cc

 private:
  std::shared_ptr<Impl> impl_;
};

// The robot's faults (scene `faults`, the control endpoint, the in-process cell), applied to the simulated
// controller serving the links and to its robot; one table for the socket cell and the in-process cell.
// Returns "" when applied, else why not (an unknown kind, a parameter that is not a number).
std::string apply_robot_fault(AbbLinkServer& controller, SimulatedRobot& robot, double now_s, const std::string& kind,
                              const nlohmann::json& parameters);

}  // namespace scancell::simulators
