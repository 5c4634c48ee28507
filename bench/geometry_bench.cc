// Pose lookup at a frame's time from a 250 Hz pose stream: runs once per camera frame in a continuous scan.
// Baseline in the same run: a linear scan for the bracketing samples instead of the binary search.
#include <benchmark/benchmark.h>

#include <random>

#include "geometry/pose_interpolation.h"

namespace {

using namespace scancell::geometry;

std::vector<TimedPose> make_stream(int samples) {
  std::vector<TimedPose> stream;
  for (int i = 0; i < samples; ++i) {
    stream.push_back(
        {0.004 * i, make_isometry(Matrix3(Eigen::AngleAxisd(1e-4 * i, Vector3::UnitZ())), Vector3(0.4 * i, 0, 1000))});
  }
  return stream;
}

void BM_InterpolatePoseAt(benchmark::State& state) {
  const auto stream = make_stream(static_cast<int>(state.range(0)));
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> time(0.0, stream.back().time_s);
  for (auto _ : state) benchmark::DoNotOptimize(interpolate_pose_at(stream, time(rng), 0.01));
}
BENCHMARK(BM_InterpolatePoseAt)->Arg(2500)->Arg(25000);

void BM_BaselineLinearSearch(benchmark::State& state) {
  const auto stream = make_stream(static_cast<int>(state.range(0)));
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> time(0.0, stream.back().time_s);
  for (auto _ : state) {
    const double t = time(rng);
    std::size_t i = 1;
    while (i + 1 < stream.size() && stream[i].time_s < t) ++i;
    const double fraction = (t - stream[i - 1].time_s) / (stream[i].time_s - stream[i - 1].time_s);
    benchmark::DoNotOptimize(interpolate_pose(stream[i - 1].base_from_flange, stream[i].base_from_flange, fraction));
  }
}
BENCHMARK(BM_BaselineLinearSearch)->Arg(2500)->Arg(25000);

}  // namespace
