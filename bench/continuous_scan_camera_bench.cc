// A continuous scan from the simulated camera (issue 7): the simulated cell's GigE Vision camera
// (simulators/gige_camera.h, Aravis' fake camera rendering every frame from the world at its mid-exposure
// time) streams full 1280×1024 Mono8 frames over loopback to the real Aravis driver (drivers/aravis) while
// the simulated robot sweeps the scanner over the mould; the frames go through the scan pipeline
// (src/scan/profile_pipeline, 2 workers) to a binary PLY, poses from the simulated robot's true motion. The
// frame rate is raised run by run until frames drop. Everything runs in this one process, in a network
// namespace of its own (GigE Vision's port 3956; needs root, else the runs are skipped).
//
// Per requested rate and GVSP packet size (0: what the driver negotiates, 1400 bytes here, as the daemon's
// default config; 8192: jumbo packets, fine on loopback and on a jumbo-frame NIC), one run of kStreamSeconds
// (Iterations(1): this measures a rate, not a loop):
//   pipeline:0   the camera and the driver only, frames discarded — the baseline: what the simulator's
//                rendering and the transport cost by themselves
//   pipeline:1   the same stream into the pipeline and the PLY writer, as a scan job does
// Counters: delivered frames per second, frames lost on the way (camera statistics: lost, incomplete,
// dropped by the driver's queue, buffer underruns), frames the pipeline dropped (its queue full), and the
// whole process's CPU time per delivered frame (simulator, driver and pipeline together; the difference
// between the two modes is the pipeline's share).
#include <benchmark/benchmark.h>
#include <sched.h>
#include <stdlib.h>
#include <sys/resource.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <thread>
#include <vector>

#include "drivers/aravis/aravis_camera.h"
#include "drivers/host_clock.h"
#include "mould_scan_frames.h"
#include "scan/profile_pipeline.h"
#include "scan/streaming_ply_writer.h"
#include "simulators/gige_camera.h"
#include "simulators/world.h"

namespace {

using namespace std::chrono_literals;
namespace drivers = scancell::drivers;
namespace simulators = scancell::simulators;
namespace scan = scancell::scan;

constexpr double kStreamSeconds = 3.0;
constexpr double kSweepSpeedMmS = 20.0;  // the scan jobs' default speed

double process_cpu_s() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
}

// The simulated cell's camera and the driver, once per process.
struct CameraRig {
  CameraRig() {
    if (::unshare(CLONE_NEWNET) != 0) {
      skipped = "needs root for a network namespace of its own (unshare -n)";
      return;
    }
    if (std::system("ip link set lo up") != 0) {
      skipped = "cannot bring loopback up in the new network namespace";
      return;
    }
    world = std::make_unique<simulators::World>(scancell::bench::scene_with_scanner_over_mould(), clock);
    simulated = std::make_unique<simulators::SimulatedGigeCamera>(*world, simulators::GigeCameraOptions{});
    use_receive_path(false, 0);
    const auto& state = world->scene();
    calibration.flange_from_scanner = state.flange_from_scanner;
    calibration.base_from_table = world->base_from_table(0.0);
    // The driver stamps frames on the host's steady clock; the world runs on the same clock at scale 1.
    world_zero_host_s = std::chrono::duration<double>(clock.wall_at(0.0).time_since_epoch()).count();
  }
  // The driver on the plain UDP socket (as under the systemd unit) or on Aravis' AF_PACKET ring (root).
  void use_receive_path(bool packet_socket, int socket_buffer_bytes) {
    if (camera && packet_socket == camera_packet_socket && socket_buffer_bytes == camera_socket_buffer_bytes) return;
    if (camera) camera->disconnect();
    drivers::aravis::AravisCameraOptions options;
    options.camera = "127.0.0.1";
    options.packet_socket = packet_socket;
    options.socket_buffer_bytes = socket_buffer_bytes;
    camera = std::make_unique<drivers::aravis::AravisCamera>("camera", options);
    camera->connect(drivers::deadline_in(5s));
    camera_packet_socket = packet_socket;
    camera_socket_buffer_bytes = socket_buffer_bytes;
  }
  double world_s(double host_s) const { return (host_s - world_zero_host_s) * clock.time_scale(); }

  std::string skipped;
  simulators::WorldClock clock{1.0};
  std::unique_ptr<simulators::World> world;
  std::unique_ptr<simulators::SimulatedGigeCamera> simulated;
  std::unique_ptr<drivers::aravis::AravisCamera> camera;
  bool camera_packet_socket = false;
  int camera_socket_buffer_bytes = 0;
  scan::CellCalibration calibration;
  double world_zero_host_s = 0.0;
  double sweep_sign = 1.0;
};

CameraRig& rig() {
  static CameraRig instance;
  return instance;
}

// The host-wide count of packets the kernel dropped at a CPU's receive backlog (net.core.netdev_max_backlog;
// /proc/net/softnet_stat, second column, hex, one line per CPU): on loopback the sender's own burst lands
// there before any socket sees it. Host-wide, so other traffic counts too; on this idle loopback it is ours.
double backlog_drops() {
  std::ifstream file("/proc/net/softnet_stat");
  std::string processed, dropped;
  double total = 0;
  std::string line;
  while (std::getline(file, line)) {
    std::istringstream fields(line);
    if (fields >> processed >> dropped) total += static_cast<double>(std::stoull(dropped, nullptr, 16));
  }
  return total;
}

// Busy threads that stand for the rest of a loaded cell computer (the API's clients, other jobs): each spins
// at normal priority for the whole run.
class BackgroundLoad {
 public:
  explicit BackgroundLoad(int threads) {
    for (int i = 0; i < threads; ++i)
      threads_.emplace_back([this] {
        volatile double sink = 0;
        while (!stop_.load(std::memory_order_relaxed)) sink = sink + 1.0;
      });
  }
  ~BackgroundLoad() {
    stop_ = true;
    for (auto& thread : threads_) thread.join();
  }

 private:
  std::atomic<bool> stop_{false};
  std::vector<std::thread> threads_;
};

scan::PipelineFrame pipeline_frame(drivers::Frame& frame) {
  scan::PipelineFrame input;
  input.pixels = std::move(frame.pixels);
  input.width_px = frame.width;
  input.height_px = frame.height;
  input.format = scancell::optics::PixelFormat::kMono8;
  input.mid_exposure_time_s = frame.mid_exposure_time_s;
  return input;
}

void BM_ContinuousScanFromSimulatedCamera(benchmark::State& state) {
  CameraRig& r = rig();
  if (!r.skipped.empty()) {
    state.SkipWithError(r.skipped.c_str());
    return;
  }
  const double requested_fps = static_cast<double>(state.range(0));
  const bool with_pipeline = state.range(1) != 0;
  const int packet_bytes = static_cast<int>(state.range(2));
  const int load_threads = static_cast<int>(state.range(3));
  r.use_receive_path(state.range(4) != 0, static_cast<int>(state.range(5)) << 20);
  drivers::CameraSettings settings;
  settings.exposure_us = 2000.0;  // the scan jobs' exposure (src/jobs/cell_setup.cc)
  settings.frame_rate_hz = requested_fps;
  settings.packet_size_bytes = packet_bytes;  // 0: the negotiated size, as the daemon's default config
  const auto report = r.camera->configure(settings, drivers::deadline_in(5s));
  std::string directory_pattern = (std::filesystem::temp_directory_path() / "scancell-camera-bench-XXXXXX").string();
  if (!::mkdtemp(directory_pattern.data())) {
    state.SkipWithError("cannot create a temporary directory");
    return;
  }
  const std::filesystem::path directory = directory_pattern;
  double delivered = 0, lost = 0, pipeline_dropped = 0, points = 0, cpu_s = 0, wall_s = 0;
  double packets_missing = 0, receive_buffer_drops = 0, backlog_dropped = 0;
  for (auto _ : state) {
    BackgroundLoad load(load_threads);
    const double backlog_before = backlog_drops();
    scan::StreamingPlyWriter writer((directory / "cloud.ply").string());
    scan::ProfilePipelineOptions options;
    options.worker_threads = 2;  // as the scan job on this 2-core machine
    std::unique_ptr<scan::ProfilePipeline> pipeline;
    if (with_pipeline) {
      pipeline = std::make_unique<scan::ProfilePipeline>(
          r.world->camera_model(), r.world->scene().laser_plane, r.calibration, options,
          [&r](double robot_time_s) -> std::optional<scancell::geometry::Isometry3> {
            return r.world->robot().true_base_from_flange(r.world_s(robot_time_s));
          },
          [&writer](const scan::ProcessedProfile& profile) { writer.add(profile.points_out_mm); });
    }
    // The robot sweeps across the mould (back and forth over the runs, so it stays there).
    const double now_world_s = r.clock.now_s();
    r.world->robot().start_linear(
        scancell::bench::sweep_target(*r.world, now_world_s, r.sweep_sign * kSweepSpeedMmS * kStreamSeconds),
        kSweepSpeedMmS, 1, now_world_s);
    r.sweep_sign = -r.sweep_sign;
    const auto before = r.camera->statistics();
    const double cpu_before_s = process_cpu_s();
    const double started_s = drivers::host_monotonic_s();
    r.camera->start_stream(drivers::deadline_in(3s));
    while (drivers::host_monotonic_s() - started_s < kStreamSeconds) {
      if (auto frame = r.camera->wait_frame(drivers::deadline_in(100ms))) {
        delivered += 1;
        if (pipeline) pipeline->push(pipeline_frame(*frame));
      }
    }
    r.camera->stop_stream(drivers::deadline_in(3s));
    wall_s += drivers::host_monotonic_s() - started_s;
    if (pipeline) {
      pipeline->finish();
      pipeline->rethrow_if_failed();
      pipeline_dropped += static_cast<double>(pipeline->statistics().frames_dropped);
      points += static_cast<double>(pipeline->statistics().points);
    }
    cpu_s += process_cpu_s() - cpu_before_s;
    writer.finish();
    const auto after = r.camera->statistics();
    lost += static_cast<double>(
        (after.frames_lost - before.frames_lost) + (after.frames_incomplete - before.frames_incomplete) +
        (after.frames_dropped - before.frames_dropped) + (after.buffer_underruns - before.buffer_underruns));
    packets_missing += static_cast<double>(after.packets_missing - before.packets_missing);
    receive_buffer_drops +=
        static_cast<double>(after.packets_dropped_by_receive_buffer - before.packets_dropped_by_receive_buffer);
    backlog_dropped += backlog_drops() - backlog_before;
  }
  std::error_code ignored;
  std::filesystem::remove_all(directory, ignored);
  state.counters["requested_fps"] = requested_fps;
  state.counters["applied_fps"] = report.applied.frame_rate_hz;
  state.counters["delivered_fps"] = wall_s > 0 ? delivered / wall_s : 0.0;
  state.counters["frames_lost_by_camera"] = lost;
  state.counters["frames_dropped_by_pipeline"] = pipeline_dropped;
  state.counters["cpu_ms_per_frame"] = delivered > 0 ? 1e3 * cpu_s / delivered : 0.0;
  state.counters["points_per_frame"] = delivered > 0 ? points / delivered : 0.0;
  state.counters["packet_bytes"] = report.applied.packet_size_bytes;
  state.counters["packets_missing"] = packets_missing;
  state.counters["dropped_socket_buffer"] = receive_buffer_drops;
  state.counters["dropped_backlog"] = backlog_dropped;
  state.counters["receive_buffer_kib"] = static_cast<double>(r.camera->statistics().receive_buffer_bytes) / 1024.0;
}
BENCHMARK(BM_ContinuousScanFromSimulatedCamera)
    ->ArgNames({"fps", "pipeline", "packet", "load", "ring", "buffer_mib"})
    // The rate table (the driver's default receive path), then where frames are lost (issue 15): busy threads,
    // the AF_PACKET ring, a fixed 4 MiB buffer, at 50 fps with 1400-byte packets.
    ->ArgsProduct({{25, 50, 100, 200}, {0, 1}, {0, 8192}, {0}, {0}, {0}})
    ->ArgsProduct({{50}, {0}, {0}, {0, 3}, {0, 1}, {0, 4}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();

}  // namespace
