// libFuzzer target over scancelld's whole request path, without the socket: the bytes of one input are a
// client's stream, framed by the server's LineFramer, each line parsed and dispatched by MethodTable::
// handle_line to the real methods (api::register_cell_methods) over a real CellStore and a JobRunner with
// every job kind as scancelld wires them, against the simulated cell's setup (config/simulated-in-process.
// json) and devices from the "simulated" driver. The table has a token (fuzz/make_corpus.py puts it in the
// seeds), so job.submit's validation is reached; the store holds active scanner, TCP and turntable
// calibrations from the simulated scene's truth, so a scan's validation goes on to its plan.
//
// The runner's threads are not started: a valid job is validated and stored, never run, and no device is
// connected. Checked on every input, beside ASan/UBSan/LSan: the same stream framed in one piece and cut at
// an input-chosen point gives the same lines, every reply is one JSON value, and no line takes more than
// 100 ms of CPU time (reported, and the input written to $SCANCELL_FUZZ_SLOW_DIR when set).
//
// State: the store and the runner's queue grow with each accepted job, so both are made anew (in a fresh
// directory) every kResetEveryInputs inputs; an input's outcome may depend on the jobs of the inputs before
// it since the last reset (job ids, job.get of an earlier job).
#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <spdlog/spdlog.h>

#include "api/cell_methods.h"
#include "api/json_rpc.h"
#include "api/line_framer.h"
#include "daemon/daemon_config.h"
#include "drivers/driver_registry.h"
#include "jobs/calibration_jobs.h"
#include "jobs/cell_devices.h"
#include "jobs/cell_operations.h"
#include "jobs/cell_setup.h"
#include "jobs/job_runner.h"
#include "jobs/safety_limits.h"
#include "jobs/scan_jobs.h"
#include "simulators/in_process_devices.h"
#include "simulators/scene_config.h"
#include "store/cell_store.h"

namespace {

using scancell::api::Json;
namespace fs = std::filesystem;

// Must match TOKEN in fuzz/make_corpus.py.
constexpr const char* kToken = "fuzz-token-0123456789abcdef";
// The line limit the framer gets: small enough that -max_len=65536 reaches too-long lines.
constexpr std::size_t kMaxLineBytes = 16 * 1024;
constexpr std::size_t kResetEveryInputs = 2000;
constexpr double kSlowInputS = 0.100;

Json read_json(const fs::path& path) {
  std::ifstream file(path);
  return Json::parse(file);
}

double thread_cpu_s() {
  timespec now{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &now);
  return static_cast<double>(now.tv_sec) + 1e-9 * static_cast<double>(now.tv_nsec);
}

// The simulated scene's truth as the calibrations the scan and validation jobs need (their validation
// plans with them); exact values do not matter here, only that they are what a calibration job stores.
Json scanner_calibration_from_scene(const scancell::simulators::CameraConfig& camera,
                                    const scancell::optics::LaserPlane& plane) {
  const auto& k = camera.intrinsics;
  const Eigen::Matrix3d rotation = camera.camera_from_scanner.linear();
  const Eigen::Vector3d translation = camera.camera_from_scanner.translation();
  Json rows = Json::array();
  for (int r = 0; r < 3; ++r) rows.push_back({rotation(r, 0), rotation(r, 1), rotation(r, 2)});
  return {{"format", "scancell.scanner_calibration"},
          {"version", 1},
          {"camera",
           {{"model", "opencv"},
            {"image_size", {camera.image_size.width_px, camera.image_size.height_px}},
            {"fx_px", k.fx_px},
            {"fy_px", k.fy_px},
            {"cx_px", k.cx_px},
            {"cy_px", k.cy_px},
            {"skew", k.skew},
            {"distortion", {{"k1", 0.0}, {"k2", 0.0}, {"k3", 0.0}, {"p1", 0.0}, {"p2", 0.0}, {"units", "normalised"}}},
            {"camera_from_scanner",
             {{"rotation", rows}, {"translation_mm", {translation.x(), translation.y(), translation.z()}}}}}},
          {"laser_plane",
           {{"a", plane.normal.x()}, {"b", plane.normal.y()}, {"c", plane.normal.z()}, {"d", plane.offset_mm}}}};
}

// What scancelld builds at start-up (src/daemon/scancelld_main.cc), minus the server and the threads.
class RequestPath {
 public:
  RequestPath() {
    spdlog::set_level(spdlog::level::off);
    const fs::path source(SCANCELL_SOURCE_DIR);
    // The in-process simulated cell's config, with its scene path made absolute.
    Json document = read_json(source / "config" / "simulated-in-process.json");
    for (const char* device : {"camera", "robot", "turntable", "stage"}) {
      document["devices"][device]["scene"] = (source / "config" / "simulated-scene.json").string();
    }
    config_ = scancell::daemon::parse_daemon_config(document).config;
    safety_ = scancell::jobs::parse_safety_limits(config_.safety);
    Json cell = config_.cell;
    cell.erase("name");
    setup_ = scancell::jobs::parse_cell_setup(cell);
    scancell::drivers::DriverRegistry registry;
    scancell::simulators::register_simulated_drivers(registry);
    auto device_json = [](const scancell::daemon::DeviceConfig& device) {
      Json out = device.settings;
      out["driver"] = device.driver;
      return out;
    };
    devices_.camera = registry.make_camera("camera", device_json(config_.camera));
    devices_.robot = registry.make_robot("robot", device_json(config_.robot));
    devices_.turntable = registry.make_axis("turntable", device_json(config_.turntable));
    devices_.stage = registry.make_axis("stage", device_json(config_.stage));

    const auto scene = scancell::simulators::SceneConfig::load(source / "config" / "simulated-scene.json");
    scanner_calibration_ = scanner_calibration_from_scene(scene.camera, scene.laser_plane);
    tcp_calibration_ = scancell::jobs::tcp_calibration_data(scene.flange_from_scanner, {{"source", "fuzzer"}});
    turntable_calibration_ =
        scancell::jobs::turntable_calibration_data(scene.turntable.base_from_table, {{"source", "fuzzer"}});

    // tmpfs when there is one: the store's fsyncs then cost nothing.
    const fs::path temporary = fs::exists("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    std::string pattern = (temporary / "scancell-fuzz-XXXXXX").string();
    if (!::mkdtemp(pattern.data())) {
      std::perror("mkdtemp");
      std::abort();
    }
    root_ = pattern;
    reset();
  }

  ~RequestPath() {
    methods_.reset();
    runner_.reset();
    store_.reset();
    std::error_code ignored;
    fs::remove_all(root_, ignored);
  }

  // One input: the stream framed whole, then again cut in two; both must give the same lines.
  void run(std::string_view stream) {
    if (++inputs_ % kResetEveryInputs == 0) reset();
    const std::vector<Framed> whole = frame(stream, stream.size());
    const std::size_t cut = stream.empty() ? 0 : static_cast<unsigned char>(stream[0]) * stream.size() / 256;
    const std::vector<Framed> split = frame(stream, cut);
    if (whole != split) {
      std::fprintf(stderr, "framing differs when the stream is cut at byte %zu\n", cut);
      std::abort();
    }
    scancell::api::CallContext context;
    context.connection_id = 1;
    scancell::api::LineLimits limits;   // the daemon's defaults (api.max_json_depth, api.max_batch_entries)
    limits.max_reply_bytes = 16 << 20;  // api.max_queued_bytes' default
    for (const Framed& framed : whole) {
      if (framed.too_long) continue;  // the server answers −32006 itself; nothing reaches the table
      if (framed.line.find_first_not_of(" \t") == std::string::npos) continue;
      // CPU time of this thread, not wall time: on a loaded machine the wall clock mostly measures waiting.
      const double started_s = thread_cpu_s();
      const scancell::api::LineReply reply = methods_->handle_line(framed.line, context, limits);
      const double elapsed_s = thread_cpu_s() - started_s;
      if (reply.text) check_reply(*reply.text);
      if (elapsed_s > slowest_s_) slowest_s_ = elapsed_s;
      if (elapsed_s > kSlowInputS) {
        ++slow_lines_;
        report_slow(framed.line, elapsed_s);
      }
    }
  }

  double slowest_s() const { return slowest_s_; }
  std::size_t slow_lines() const { return slow_lines_; }

 private:
  struct Framed {
    bool too_long = false;
    std::size_t discarded_bytes = 0;
    std::string line;
    bool operator==(const Framed&) const = default;
  };

  // Feeds the stream as two segments [0, cut) and [cut, end), as the server feeds its read chunks.
  static std::vector<Framed> frame(std::string_view stream, std::size_t cut) {
    scancell::api::LineFramer framer(kMaxLineBytes);
    std::vector<Framed> out;
    for (std::string_view segment : {stream.substr(0, cut), stream.substr(cut)}) {
      while (!segment.empty()) {
        std::size_t consumed = 0;
        const auto event = framer.feed(segment, consumed);
        if (consumed == 0 || consumed > segment.size()) {
          std::fprintf(stderr, "LineFramer::feed consumed %zu of %zu bytes\n", consumed, segment.size());
          std::abort();
        }
        segment.remove_prefix(consumed);
        if (event == scancell::api::LineFramer::Event::line) {
          if (framer.line().size() > kMaxLineBytes) std::abort();
          out.push_back({false, 0, framer.line()});
        } else if (event == scancell::api::LineFramer::Event::too_long) {
          if (framer.discarded_bytes() <= kMaxLineBytes) std::abort();
          out.push_back({true, framer.discarded_bytes(), {}});
        }
      }
    }
    return out;
  }

  // A reply is one JSON value: an object, or an array of objects for a batch.
  static void check_reply(const std::string& text) {
    const Json reply = Json::parse(text, nullptr, /*allow_exceptions=*/false);
    const bool ok = reply.is_object() || (reply.is_array() && !reply.empty());
    if (!ok || text.find('\n') != std::string::npos) {
      std::fprintf(stderr, "reply is not one JSON object or batch: %.200s\n", text.c_str());
      std::abort();
    }
  }

  void report_slow(const std::string& line, double elapsed_s) const {
    std::fprintf(stderr, "SLOW INPUT: a line of %zu bytes took %.1f ms of CPU: %.300s\n", line.size(), elapsed_s * 1e3,
                 line.c_str());
    if (const char* directory = std::getenv("SCANCELL_FUZZ_SLOW_DIR")) {
      const fs::path path = fs::path(directory) / ("slow-" + std::to_string(static_cast<long>(elapsed_s * 1e3)) +
                                                   "ms-" + std::to_string(std::hash<std::string>{}(line)));
      std::ofstream(path, std::ios::binary) << line << "\n";
    }
  }

  // A new store (fresh directory, the three calibrations active), runner and method table.
  void reset() {
    methods_.reset();
    runner_.reset();
    store_.reset();
    const fs::path state = root_ / ("state-" + std::to_string(resets_++));
    std::error_code ignored;
    fs::remove_all(root_ / ("state-" + std::to_string(resets_ - 2)), ignored);
    store_ = std::make_unique<scancell::store::CellStore>(state);
    store_->activate_calibration(store_->add_calibration("scanner", scanner_calibration_));
    store_->activate_calibration(store_->add_calibration("tcp", tcp_calibration_));
    store_->activate_calibration(store_->add_calibration("turntable", turntable_calibration_));
    runner_ = std::make_unique<scancell::jobs::JobRunner>(*store_);
    const scancell::jobs::CellContext cell{devices_, safety_, setup_};
    runner_->add_kind(scancell::jobs::make_calibrate_scanner_job(cell, *store_));
    runner_->add_kind(scancell::jobs::make_calibrate_tcp_job(cell, *store_));
    runner_->add_kind(scancell::jobs::make_calibrate_turntable_job(cell, *store_));
    runner_->add_kind(scancell::jobs::make_calibrate_time_offset_job(cell, *store_));
    runner_->add_kind(scancell::jobs::make_validate_job(cell, *store_));
    runner_->add_kind(scancell::jobs::make_scan_job(cell, *store_));
    runner_->add_kind(scancell::jobs::make_reprocess_job(*store_));
    methods_ = std::make_unique<scancell::api::MethodTable>();
    // SCANCELL_FUZZ_NO_TOKEN=1: the daemon as a local process without the token sees it (every token method
    // refused), which leaves the validation of jobs out and so runs thousands of inputs a second.
    const char* no_token = std::getenv("SCANCELL_FUZZ_NO_TOKEN");
    methods_->set_token(no_token && std::string(no_token) == "1" ? "" : kToken);
    scancell::api::CellInfo info;
    info.cell_name = config_.cell_name;
    info.version = "fuzz";
    info.uptime_s = [] { return 1.0; };
    info.device_status = [this] { return devices_.status(); };
    scancell::api::register_cell_methods(*methods_, *runner_, *store_, info);
  }

  scancell::daemon::DaemonConfig config_;
  scancell::jobs::SafetyLimits safety_;
  scancell::jobs::CellSetup setup_;
  scancell::jobs::CellDevices devices_;
  Json scanner_calibration_, tcp_calibration_, turntable_calibration_;
  fs::path root_;
  std::unique_ptr<scancell::store::CellStore> store_;
  std::unique_ptr<scancell::jobs::JobRunner> runner_;
  std::unique_ptr<scancell::api::MethodTable> methods_;
  std::size_t inputs_ = 0;
  std::size_t resets_ = 0;
  double slowest_s_ = 0.0;
  std::size_t slow_lines_ = 0;
};

RequestPath* request_path = nullptr;

// At exit: the slowest line, then the store's directory removed.
void report_slowest_and_clean_up() {
  if (!request_path) return;
  std::fprintf(stderr, "request_path_fuzzer: slowest line %.1f ms; %zu lines over %.0f ms\n",
               request_path->slowest_s() * 1e3, request_path->slow_lines(), kSlowInputS * 1e3);
  delete request_path;
  request_path = nullptr;
}

}  // namespace

// For fuzz/replay_main.cc, which fails the suite on a slow line.
std::size_t request_path_slow_lines() { return request_path ? request_path->slow_lines() : 0; }
double request_path_slowest_line_s() { return request_path ? request_path->slowest_s() : 0.0; }

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // Kept for the whole process: libFuzzer runs inputs until it exits.
  request_path = new RequestPath();
  std::atexit(report_slowest_and_clean_up);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  request_path->run(std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
