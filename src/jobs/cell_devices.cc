#include "jobs/cell_devices.h"

#include "drivers/device_error.h"
#include "jobs/job_timeouts.h"

namespace scancell::jobs {
namespace {

const drivers::Device* device_by_name(const CellDevices& devices, const std::string& name) {
  if (name == "camera") return devices.camera.get();
  if (name == "robot") return devices.robot.get();
  if (name == "turntable") return devices.turntable.get();
  if (name == "stage") return devices.stage.get();
  return nullptr;
}

}  // namespace

std::string CellDevices::stop_motion() noexcept {
  std::string problems;
  auto attempt = [&](const char* name, auto&& stop) {
    try {
      stop();
    } catch (const std::exception& error) {
      problems += std::string(problems.empty() ? "" : "; ") + name + ": " + error.what();
    }
  };
  if (robot && robot->state() != drivers::DeviceState::disconnected) {
    attempt("robot", [&] { robot->stop(drivers::deadline_in(kDeviceStop)); });
  }
  if (turntable && turntable->state() != drivers::DeviceState::disconnected) {
    attempt("turntable", [&] { turntable->stop(drivers::deadline_in(kDeviceStop)); });
  }
  if (stage && stage->state() != drivers::DeviceState::disconnected) {
    attempt("stage", [&] { stage->stop(drivers::deadline_in(kDeviceStop)); });
  }
  return problems;
}

nlohmann::json CellDevices::status() const {
  nlohmann::json out = nlohmann::json::object();
  for (const char* name : {"camera", "robot", "turntable", "stage"}) {
    const drivers::Device* device = device_by_name(*this, name);
    if (!device) {
      out[name] = {{"state", "not_configured"}};
      continue;
    }
    out[name] = {{"state", drivers::device_state_name(device->state())}};
    const std::string detail = device->state_detail();
    if (!detail.empty()) out[name]["detail"] = detail;
  }
  return out;
}

void CellDevices::require_ready(std::initializer_list<const char*> names) const {
  for (const char* name : names) {
    const drivers::Device* device = device_by_name(*this, name);
    if (!device) throw drivers::DeviceError(name, drivers::DeviceErrorKind::not_connected, "not configured");
    const auto state = device->state();
    if (state != drivers::DeviceState::ready && state != drivers::DeviceState::busy) {
      std::string message = std::string("not ready (") + drivers::device_state_name(state) + ")";
      if (const std::string detail = device->state_detail(); !detail.empty()) message += ": " + detail;
      throw drivers::DeviceError(name, drivers::DeviceErrorKind::not_connected, message);
    }
  }
}

}  // namespace scancell::jobs
