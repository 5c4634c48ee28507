#pragma once
// The scancell API's methods (api/PROTOCOL.md), translated between JSON-RPC and the jobs facade: the job
// runner and the store. Never the drivers: device state reaches the API through `device_status`.

#include <functional>
#include <string>

#include "api/json_rpc.h"

namespace scancell::jobs {
class JobRunner;
class CameraPreviewer;
}  // namespace scancell::jobs
namespace scancell::store {
class CellStore;
}

namespace scancell::api {

struct CellInfo {
  std::string cell_name;
  std::string version;
  std::function<Json()> device_status;  // {"camera": {...}, "robot": {...}, ...}; called on the io thread
  std::function<double()> uptime_s;
  // The console's live camera view (camera.preview); without it the method says there is no camera.
  jobs::CameraPreviewer* camera_preview = nullptr;
};

// Largest chunk cloud.read returns (raw bytes, before base64).
inline constexpr std::size_t kMaxCloudChunkBytes = 512 * 1024;

// Registers every method on `methods`. The runner, the store and the info must outlive the table.
void register_cell_methods(MethodTable& methods, jobs::JobRunner& runner, store::CellStore& store, CellInfo info);

// The notification sent to every client when a job changes (state or progress).
inline constexpr const char* kJobChangedNotification = "job.changed";

// Standard base64 (RFC 4648) of `data`. Hand-written: Boost has it only in a detail namespace.
std::string base64_encode(const std::string& data);

}  // namespace scancell::api
