#pragma once
// Internal to the in-process devices (in_process_devices.h): the link between a driver and its simulated
// device, with the faults a cable, a switch or a busy controller would cause (the axes' in-memory register
// bus carries its requests over one), and the factories of the device classes still implemented here.

#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "drivers/device_error.h"
#include "drivers/host_clock.h"
#include "simulators/corrupt_reply.h"
#include "simulators/in_process_devices.h"

namespace scancell::simulators {

class InProcessLink {
 public:
  explicit InProcessLink(std::string device) : device_(std::move(device)) {}

  // Faults.
  void drop();               // the link breaks now (a pulled cable); it can be opened again at once
  void set_down(bool down);  // while down, the link breaks and cannot be opened
  void set_reply_delay_ms(double delay_ms);
  void drop_next_replies(int count);
  // An axis drive's link: the next `count` replies that would be correct come malformed as `kind` says
  // (the in-memory register bus takes them with take_corrupt_reply() and returns what libmodbus makes of
  // them). A later call replaces the count and the kind; 0 ends it.
  void corrupt_next_replies(int count, CorruptReply kind);
  std::optional<CorruptReply> take_corrupt_reply();
  // The camera's stream: each packet is lost with this probability (0 = none), drawn from a generator
  // seeded with `seed`.
  void set_packet_loss(double ratio, std::uint64_t seed);
  double packet_loss(std::uint64_t& seed) const;

  // Opens the link; throws DeviceError(link_lost) while it is down. Returns the link's generation, which a
  // later drop changes.
  std::uint64_t open(drivers::Deadline deadline, const std::string& what);
  // Whether the link opened at `generation` still holds.
  bool intact(std::uint64_t generation) const;
  bool down() const;
  std::uint64_t generation() const;
  // One request and its reply over the link opened at `generation`: throws DeviceError(link_lost) when the
  // link broke, DeviceError(timeout) when the reply is dropped or delayed past the deadline.
  void request(std::uint64_t generation, const std::string& what, drivers::Deadline deadline);
  // Sleeps until `until` or until the link opened at `generation` breaks; false when it broke.
  bool sleep_until(std::uint64_t generation, drivers::HostClock::time_point until) const;

  const std::string& device() const { return device_; }
  [[noreturn]] void throw_lost(const std::string& what) const;

 private:
  bool intact_locked(std::uint64_t generation) const { return !down_ && generation == generation_; }

  std::string device_;
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  std::uint64_t generation_ = 1;
  bool down_ = false;
  double reply_delay_ms_ = 0.0;
  int replies_to_drop_ = 0;
  int replies_to_corrupt_ = 0;
  CorruptReply corrupt_kind_ = CorruptReply::transaction_id;
  double packet_loss_ = 0.0;
  std::uint64_t packet_loss_seed_ = 1;
};

std::unique_ptr<drivers::Camera> make_in_process_camera(const std::string& name, std::shared_ptr<InProcessCell> cell,
                                                        InProcessLink& link, const InProcessCameraOptions& options);

}  // namespace scancell::simulators
