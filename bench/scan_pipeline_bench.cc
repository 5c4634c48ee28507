// The scan pipeline alone (issue 7): frames from memory → stripe points on worker threads → scanner points →
// cell points through the chain → a binary PLY on disk (src/scan/profile_pipeline + streaming_ply_writer).
// The frames are the simulator's own renderings of a pass over the mould (bench/mould_scan_frames.h),
// rendered once before the timing; each one is copied into a new buffer when it is pushed, as the camera
// driver hands the pipeline a new buffer per frame. Cases, all in the same run:
//   BM_ReadPassSum                 a plain pass summing every byte of a frame: the memory-bound floor
//   BM_CopyFrameToNewBuffer        a new 1.3 MB buffer and a copy per frame: the hand-over the driver does
//   BM_StripeExtractorOnly         the stripe extractor alone on one thread (the pipeline's main cost)
//   BM_ExtractTriangulateChain     extractor + triangulation + chain on one thread, no queue, no file
//   BM_PipelineToPly/workers:N     the whole pipeline with N worker threads and the PLY writer as its sink
// Frames/s are wall-clock rates (UseRealTime); CPU time is the whole process's (MeasureProcessCPUTime), so it
// counts every worker thread and the producer.
#include <benchmark/benchmark.h>
#include <stdlib.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <thread>

#include "mould_scan_frames.h"
#include "optics/stripe_extractor.h"
#include "scan/profile_pipeline.h"
#include "scan/streaming_ply_writer.h"

namespace {

using scancell::bench::MouldScanFrames;

constexpr int kPoolFrames = 32;   // 42 MB of 1280×1024 Mono8: well outside the caches
constexpr int kBatchFrames = 64;  // frames per timed iteration of the whole pipeline

const MouldScanFrames& frames() {
  static const MouldScanFrames rendered = scancell::bench::render_mould_scan_frames(kPoolFrames);
  return rendered;
}

scancell::optics::ImageView view_of(const MouldScanFrames& f, std::size_t i) {
  scancell::optics::ImageView view;
  view.data = f.pixels[i % f.frame_count()].data();
  view.width_px = f.width_px;
  view.height_px = f.height_px;
  view.format = scancell::optics::PixelFormat::kMono8;
  view.stride_bytes = f.width_px;
  return view;
}

void set_frame_counters(benchmark::State& state, double frames_done, double points_done) {
  state.counters["frames_per_s"] = benchmark::Counter(frames_done, benchmark::Counter::kIsRate);
  state.counters["points_per_frame"] = frames_done > 0 ? points_done / frames_done : 0.0;
}

void BM_ReadPassSum(benchmark::State& state) {
  const MouldScanFrames& f = frames();
  std::size_t i = 0;
  for (auto _ : state) {
    const auto& pixels = f.pixels[i++ % f.frame_count()];
    std::uint64_t sum = 0;
    for (const std::uint8_t value : pixels) sum += value;
    benchmark::DoNotOptimize(sum);
  }
  set_frame_counters(state, static_cast<double>(state.iterations()), 0.0);
  state.counters["stripe_rows_drawn"] = f.mean_stripe_rows();  // by the renderer, per frame
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * f.width_px * f.height_px);
}
BENCHMARK(BM_ReadPassSum)->Unit(benchmark::kMicrosecond)->UseRealTime();

// What handing a frame over costs before any processing: a new buffer and a copy of 1.3 MB, as the driver
// does for every frame (drivers::Frame owns its pixels) and as BM_PipelineToPly does per push.
void BM_CopyFrameToNewBuffer(benchmark::State& state) {
  const MouldScanFrames& f = frames();
  std::size_t i = 0;
  for (auto _ : state) {
    scancell::scan::PipelineFrame frame = f.pipeline_frame(i++, 0.0);
    benchmark::DoNotOptimize(frame.pixels.data());
    benchmark::ClobberMemory();
  }
  set_frame_counters(state, static_cast<double>(state.iterations()), 0.0);
}
BENCHMARK(BM_CopyFrameToNewBuffer)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_StripeExtractorOnly(benchmark::State& state) {
  const MouldScanFrames& f = frames();
  scancell::optics::StripeExtractor extractor{scancell::optics::StripeExtractorOptions{}};
  std::vector<scancell::optics::StripePoint> stripe;
  std::size_t i = 0;
  double points = 0;
  for (auto _ : state) {
    extractor.extract(view_of(f, i++), stripe);
    for (const auto& point : stripe) points += point.valid ? 1 : 0;
    benchmark::DoNotOptimize(stripe.data());
  }
  set_frame_counters(state, static_cast<double>(state.iterations()), points);
}
BENCHMARK(BM_StripeExtractorOnly)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_ExtractTriangulateChain(benchmark::State& state) {
  const MouldScanFrames& f = frames();
  scancell::optics::StripeExtractor extractor{scancell::optics::StripeExtractorOptions{}};
  std::vector<scancell::optics::StripePoint> stripe;
  std::vector<scancell::geometry::Vector3> points_mm;
  std::size_t i = 0;
  double points = 0;
  for (auto _ : state) {
    const std::size_t k = i++ % f.frame_count();
    extractor.extract(view_of(f, k), stripe);
    const auto output_from_scanner = scancell::scan::output_from_scanner(f.calibration, f.base_from_flange[k], 0.0,
                                                                         scancell::scan::OutputFrame::kBaseAtZero);
    points_mm.clear();
    for (const auto& point : stripe) {
      if (!point.valid) continue;
      if (const auto p = scancell::optics::triangulate(*f.camera, f.laser_plane, {point.u_px, point.v_px})) {
        points_mm.push_back(output_from_scanner * *p);
      }
    }
    points += static_cast<double>(points_mm.size());
    benchmark::DoNotOptimize(points_mm.data());
  }
  set_frame_counters(state, static_cast<double>(state.iterations()), points);
}
BENCHMARK(BM_ExtractTriangulateChain)->Unit(benchmark::kMicrosecond)->UseRealTime();

// A temporary directory for the clouds, removed at exit.
struct TempDirectory {
  TempDirectory() {
    std::string pattern = (std::filesystem::temp_directory_path() / "scancell-pipeline-bench-XXXXXX").string();
    if (!::mkdtemp(pattern.data())) throw std::runtime_error("cannot create a temporary directory");
    path = pattern;
  }
  ~TempDirectory() {
    std::error_code ignored;
    std::filesystem::remove_all(path, ignored);
  }
  std::filesystem::path path;
};

void BM_PipelineToPly(benchmark::State& state) {
  const MouldScanFrames& f = frames();
  TempDirectory directory;
  scancell::scan::ProfilePipelineOptions options;
  options.worker_threads = static_cast<int>(state.range(0));
  double frames_done = 0, points_done = 0, dropped = 0;
  std::int64_t bytes_on_disk = 0;
  double time_s = 0.0;
  for (auto _ : state) {
    scancell::scan::StreamingPlyWriter writer((directory.path / "cloud.ply").string());
    scancell::scan::ProfilePipeline pipeline(
        *f.camera, f.laser_plane, f.calibration, options, [](double) { return std::nullopt; },
        [&writer](const scancell::scan::ProcessedProfile& profile) { writer.add(profile.points_out_mm); });
    for (int i = 0; i < kBatchFrames; ++i) {
      // The producer keeps the queue from overflowing (a dropped frame is not a processed one): it waits
      // for a free slot instead of retrying a push, so the drop counter stays an honest 0.
      while (pipeline.statistics().frames_in - pipeline.statistics().profiles >= options.queue_frames) {
        std::this_thread::sleep_for(std::chrono::microseconds(50));
      }
      pipeline.push(f.pipeline_frame(static_cast<std::size_t>(i), time_s));
      time_s += 0.01;
    }
    pipeline.finish();
    pipeline.rethrow_if_failed();
    bytes_on_disk = writer.finish();
    const auto statistics = pipeline.statistics();
    frames_done += static_cast<double>(statistics.profiles);
    points_done += static_cast<double>(statistics.points);
    dropped += static_cast<double>(statistics.frames_dropped);
  }
  set_frame_counters(state, frames_done, points_done);
  state.counters["frames_dropped"] = dropped;
  state.counters["ply_MB_per_batch"] = static_cast<double>(bytes_on_disk) / 1e6;
  state.SetItemsProcessed(static_cast<std::int64_t>(frames_done));
}
BENCHMARK(BM_PipelineToPly)
    ->ArgName("workers")
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();

}  // namespace
