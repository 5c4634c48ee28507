// Peak memory of the scan pipeline for a scan of a given size (issue 7: a 20 M-point scan may take no more
// than 1.5× the memory of a 1 M-point one). One size per process, so each peak is its own:
//
//     scan_pipeline_peak_memory --points 1000000 [--workers 2] [--pool-frames 16]
//
// Renders a small pool of realistic frames over the mould (bench/mould_scan_frames.h), then resets the
// kernel's peak-RSS mark (/proc/self/clear_refs "5", so the renderer's own peak does not hide the
// pipeline's), pushes frames through the pipeline to a binary PLY in a temporary directory (deleted after)
// until the cloud holds the asked number of points, and prints one JSON line: the RSS when the run started,
// the peak RSS during the run (getrusage ru_maxrss, which the reset covers, and VmHWM), their difference,
// the points, frames and the file's size. Not a Google Benchmark: it measures memory once, not time.
#include <stdlib.h>
#include <sys/resource.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <thread>

#include "mould_scan_frames.h"
#include "scan/profile_pipeline.h"
#include "scan/streaming_ply_writer.h"

namespace {

// A field of /proc/self/status in kB ("VmRSS", "VmHWM"), or −1.
long status_kb(const std::string& field) {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stol(line.substr(field.size() + 1));
  }
  return -1;
}

long max_rss_kb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss;  // kB on Linux
}

bool reset_peak_rss() {
  std::ofstream clear("/proc/self/clear_refs");
  clear << "5";
  clear.flush();
  return static_cast<bool>(clear);
}

long long argument(int argc, char** argv, const std::string& name, long long fallback) {
  for (int i = 1; i + 1 < argc; ++i) {
    if (argv[i] == name) return std::stoll(argv[i + 1]);
  }
  return fallback;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const long long target_points = argument(argc, argv, "--points", 0);
    const int workers = static_cast<int>(argument(argc, argv, "--workers", 2));
    const int pool_frames = static_cast<int>(argument(argc, argv, "--pool-frames", 16));
    if (target_points < 1 || pool_frames < 1) {
      std::fprintf(stderr, "usage: %s --points N [--workers 2] [--pool-frames 16]\n", argv[0]);
      return 2;
    }
    const scancell::bench::MouldScanFrames frames = scancell::bench::render_mould_scan_frames(pool_frames);
    const long setup_peak_kb = max_rss_kb();
    const bool reset = reset_peak_rss();
    const long start_rss_kb = status_kb("VmRSS");

    std::string pattern = (std::filesystem::temp_directory_path() / "scancell-peak-memory-XXXXXX").string();
    if (!::mkdtemp(pattern.data())) throw std::runtime_error("cannot create a temporary directory");
    const std::filesystem::path directory = pattern;
    scancell::scan::ProfilePipelineStatistics statistics;
    std::int64_t ply_bytes = 0;
    const auto started = std::chrono::steady_clock::now();
    {
      scancell::scan::StreamingPlyWriter writer((directory / "cloud.ply").string());
      scancell::scan::ProfilePipelineOptions options;
      options.worker_threads = workers;
      scancell::scan::ProfilePipeline pipeline(
          *frames.camera, frames.laser_plane, frames.calibration, options, [](double) { return std::nullopt; },
          [&writer](const scancell::scan::ProcessedProfile& profile) { writer.add(profile.points_out_mm); });
      std::size_t pushed = 0;
      while (true) {
        const auto now = pipeline.statistics();
        if (static_cast<long long>(now.points) >= target_points) break;
        pipeline.rethrow_if_failed();
        if (now.frames_in - now.profiles >= options.queue_frames) {  // wait for a slot: no frame dropped
          std::this_thread::sleep_for(std::chrono::microseconds(50));
          continue;
        }
        pipeline.push(frames.pipeline_frame(pushed, 0.01 * static_cast<double>(pushed)));
        ++pushed;
      }
      pipeline.finish();
      pipeline.rethrow_if_failed();
      statistics = pipeline.statistics();
      ply_bytes = writer.finish();
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const long run_peak_kb = max_rss_kb();
    const long run_hwm_kb = status_kb("VmHWM");
    std::error_code ignored;
    std::filesystem::remove_all(directory, ignored);
    std::printf(
        "{\"points\": %llu, \"frames\": %llu, \"frames_dropped\": %llu, \"ply_bytes\": %lld, \"workers\": %d, "
        "\"pool_frames\": %d, \"pool_MB\": %.1f, \"seconds\": %.2f, \"setup_peak_rss_kB\": %ld, "
        "\"peak_reset\": %s, \"start_rss_kB\": %ld, \"run_peak_rss_kB\": %ld, \"run_VmHWM_kB\": %ld, "
        "\"growth_kB\": %ld}\n",
        static_cast<unsigned long long>(statistics.points), static_cast<unsigned long long>(statistics.profiles),
        static_cast<unsigned long long>(statistics.frames_dropped), static_cast<long long>(ply_bytes), workers,
        pool_frames, static_cast<double>(frames.bytes()) / 1e6, seconds, setup_peak_kb, reset ? "true" : "false",
        start_rss_kb, run_peak_kb, run_hwm_kb, run_peak_kb - start_rss_kb);
    return 0;
  } catch (const std::exception& error) {
    std::fprintf(stderr, "scan_pipeline_peak_memory: %s\n", error.what());
    return 1;
  }
}
