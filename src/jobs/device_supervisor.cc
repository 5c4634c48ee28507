#include "jobs/device_supervisor.h"

#include <spdlog/spdlog.h>

namespace scancell::jobs {
namespace {

constexpr auto kTick = std::chrono::milliseconds(250);
constexpr auto kMaxPause = std::chrono::milliseconds(30000);

}  // namespace

DeviceSupervisor::DeviceSupervisor(CellDevices& devices, MayReconnect may_reconnect, Listener listener)
    : devices_(devices), may_reconnect_(std::move(may_reconnect)), listener_(std::move(listener)) {}

DeviceSupervisor::~DeviceSupervisor() { stop(); }

void DeviceSupervisor::start() {
  thread_ = std::thread([this] { loop(); });
}

void DeviceSupervisor::stop() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void DeviceSupervisor::loop() {
  while (true) {
    {
      std::unique_lock lock(mutex_);
      wake_.wait_for(lock, kTick, [this] { return stopping_; });
      if (stopping_) return;
    }
    // The camera last: its connect can block for seconds (after an unclean stop the camera keeps the dead
    // daemon's control channel until its GigE Vision heartbeat times out), and the others need not wait.
    check("robot", devices_.robot.get());
    check("turntable", devices_.turntable.get());
    check("stage", devices_.stage.get());
    check("camera", devices_.camera.get());
  }
}

void DeviceSupervisor::check(const char* name, drivers::Device* device) {
  if (!device) return;
  Backoff& backoff = backoff_[name];
  auto report = [&] {
    const std::string state = drivers::device_state_name(device->state());
    if (state == backoff.last_state) return;
    backoff.last_state = state;
    nlohmann::json status = {{"state", state}};
    if (const std::string detail = device->state_detail(); !detail.empty()) status["detail"] = detail;
    if (listener_) listener_(name, status);
  };
  report();
  const auto state = device->state();
  const bool needs_connect = state == drivers::DeviceState::disconnected || state == drivers::DeviceState::fault;
  const auto now = std::chrono::steady_clock::now();
  if (!needs_connect || now < backoff.next_attempt || !may_reconnect_()) return;
  try {
    device->connect(drivers::deadline_in(kConnectBudget));
    spdlog::info("{} connected", name);
    backoff.pause = std::chrono::milliseconds(1000);
  } catch (const std::exception& error) {
    spdlog::warn("{} could not connect: {} (next try in {} s)", name, error.what(), backoff.pause.count() / 1000.0);
    backoff.next_attempt = std::chrono::steady_clock::now() + backoff.pause;
    backoff.pause = std::min(backoff.pause * 2, kMaxPause);
  }
  report();
}

}  // namespace scancell::jobs
