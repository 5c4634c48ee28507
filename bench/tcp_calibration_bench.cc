// TCP calibration speed (issue 4): 60 poses × 20 profiles × ~500 points = ~600 000 points, one core.
// Goal: the improved solver under 2 s. Baselines in the same run, on the same data: the improved problem
// solved by Ceres instead of the hand-written Schur LM, without the per-pose model, the paper's eq. (14)
// solver (Ceres autodiff, one residual block per point), and the initial value alone.
#include <benchmark/benchmark.h>

#include <random>

#include "calib/sphere_pose_planner.h"
#include "calib/synthetic_sphere_scan.h"
#include "calib/tcp_calibration.h"

namespace {

using namespace scancell::calib;

constexpr double kRadiusMm = 15.38;

const std::vector<TcpObservation>& benchmark_observations() {
  static const std::vector<TcpObservation> observations = [] {
    auto scanner = SyntheticScannerModel::paper_like();
    // The full visible half-circle would hold 2× this; clipping by the field leaves ~500 per profile.
    scanner.points_per_profile = 640;
    const scancell::geometry::Vector3 sphere(1250.0, 150.0, 450.0);
    TcpPosePlanOptions plan_options;
    plan_options.num_poses = 60;
    const auto plan = plan_tcp_poses(sphere, kRadiusMm, paper_flange_from_scanner(), scanner, plan_options);
    std::mt19937_64 rng(42);
    return tcp_observations(simulate_sphere_scan(scanner, paper_flange_from_scanner(), sphere, kRadiusMm,
                                                 plan.base_from_flange, SphereScanNoise{0.01, 0.02, 0.0}, 20, rng));
  }();
  return observations;
}

TcpCalibrationOptions options() {
  TcpCalibrationOptions options;
  options.sphere_radius_mm = kRadiusMm;
  return options;
}

void report_counters(benchmark::State& state, const TcpCalibrationReport& report) {
  const auto error = scancell::geometry::difference(*report.flange_from_scanner, paper_flange_from_scanner());
  state.counters["points"] = static_cast<double>(report.num_points);
  state.counters["translation_error_mm"] = error.translation_mm;
}

void BM_TcpCalibrationImproved(benchmark::State& state) {
  const auto& observations = benchmark_observations();
  TcpCalibrationReport report;
  for (auto _ : state) {
    report = calibrate_tcp(observations, options());
    benchmark::DoNotOptimize(report);
  }
  report_counters(state, report);
}

void BM_TcpCalibrationImprovedCeresPointSolver(benchmark::State& state) {
  const auto& observations = benchmark_observations();
  auto with_ceres = options();
  with_ceres.use_ceres_point_solver = true;
  TcpCalibrationReport report;
  for (auto _ : state) {
    report = calibrate_tcp(observations, with_ceres);
    benchmark::DoNotOptimize(report);
  }
  report_counters(state, report);
}

void BM_TcpCalibrationImprovedWithoutPoseModel(benchmark::State& state) {
  const auto& observations = benchmark_observations();
  auto no_pose_model = options();
  no_pose_model.model_pose_error = false;
  TcpCalibrationReport report;
  for (auto _ : state) {
    report = calibrate_tcp(observations, no_pose_model);
    benchmark::DoNotOptimize(report);
  }
  report_counters(state, report);
}

void BM_TcpCalibrationPaperBaseline(benchmark::State& state) {
  const auto& observations = benchmark_observations();
  TcpCalibrationReport report;
  for (auto _ : state) {
    report = calibrate_tcp_paper(observations, options());
    benchmark::DoNotOptimize(report);
  }
  report_counters(state, report);
}

void BM_TcpInitialValueOnly(benchmark::State& state) {
  const auto& observations = benchmark_observations();
  for (auto _ : state) benchmark::DoNotOptimize(find_initial_flange_from_scanner(observations, options()));
}

BENCHMARK(BM_TcpCalibrationImproved)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_TcpCalibrationImprovedCeresPointSolver)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_TcpCalibrationImprovedWithoutPoseModel)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_TcpCalibrationPaperBaseline)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_TcpInitialValueOnly)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
