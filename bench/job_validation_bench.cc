// What validating a job costs (issue 14): JobKind::validate() on the most expensive request each kind
// accepts within src/jobs/job_limits.h, against the simulated cell's config with its scene's true
// calibrations (tests/jobs/truth_calibrations.h). Validation runs on an API worker thread, beside the jobs;
// the ranges are chosen so that the worst of these stays within ~50 ms. The baseline in the same run: each
// kind's default request (what a client that gives no fields asks).
#include <benchmark/benchmark.h>

#include <filesystem>
#include <fstream>
#include <memory>

#include "support/temp_directory.h"
#include "truth_calibrations.h"

namespace {

using Json = nlohmann::json;
using namespace scancell;

struct Cell {
  Cell() {
    jobs::test_cell::store_truth_calibrations(store, jobs::test_cell::simulated_scene());
    scan_job = store.create_job("scan", Json::object());
    std::ofstream(directory.path() / "recordings" / ("job-" + std::to_string(scan_job) + "-profiles.jsonl")) << "{}\n";
  }
  testing::TempDirectory directory{"job-validation-bench"};
  store::CellStore store{directory.path()};
  jobs::test_cell::ValidationCell cell{store};
  std::int64_t scan_job = 0;
};

Cell& cell() {
  static Cell instance;
  return instance;
}

Json list(std::size_t count, double first, double step) {
  Json values = Json::array();
  for (std::size_t i = 0; i < count; ++i) values.push_back(first + step * static_cast<double>(i));
  return values;
}

const Json kMouldBox = {{"min_table_mm", {-250.0, -300.0, 100.0}}, {"max_table_mm", {100.0, 0.0, 137.0}}};

Json explicit_passes(std::size_t count) {
  const Json start = {{"x", 1100.0}, {"y", -300.0}, {"z", 1000.0}, {"qw", 0.0}, {"qx", 0.0}, {"qy", 1.0}, {"qz", 0.0}};
  Json end = start;
  end["y"] = 300.0;
  return Json(
      std::vector<Json>(count, Json{{"table_angle_deg", 0.0}, {"start", start}, {"end", end}, {"speed_mm_s", 250}}));
}

// The most expensive accepted request of each kind (every list at its cap, the costliest options).
Json largest(const std::string& kind) {
  if (kind == "calibrate_scanner") return {{"stage_positions_mm", list(50, 0.0, 1.0)}};
  if (kind == "calibrate_tcp") return {{"poses", 120}, {"profiles_per_pose", 20}, {"speed_mm_s", 250}};
  if (kind == "calibrate_turntable") return {{"angles_deg", list(36, -350.0, 20.0)}, {"speed_mm_s", 250}};
  if (kind == "calibrate_time_offset") return {{"pairs", 20}, {"speed_mm_s", 250}};
  if (kind == "validate") return {{"angles_deg", list(36, -350.0, 20.0)}, {"speed_mm_s", 250}};
  // A box planned at as many angles as the pass cap lets through, no yaw given (the planner tries two).
  if (kind == "scan_box") {
    return {{"box", kMouldBox},
            {"table_angles_deg", list(6, 0.0, 60.0)},
            {"speed_mm_s", 250},
            {"profile_spacing_mm", 0.25},
            {"run_in_mm", 200}};
  }
  // A box as wide as the length cap lets through at one angle: fewer passes, each metres long (the planner
  // trims each to the arm's reach by sampling it).
  if (kind == "scan_box_wide") {
    return {{"box", {{"min_table_mm", {-430.0, -430.0, 0.0}}, {"max_table_mm", {430.0, 430.0, 24.0}}}},
            {"table_angles_deg", {0}},
            {"run_in_mm", 200},
            {"profile_spacing_mm", 2.0}};
  }
  if (kind == "scan_passes") return {{"passes", explicit_passes(200)}, {"label", std::string(200, 'x')}};
  return {{"scan_job_id", cell().scan_job}};  // reprocess
}

Json smallest(const std::string& kind) {
  if (kind == "scan_box" || kind == "scan_box_wide") return {{"box", kMouldBox}, {"table_angles_deg", {0}}};
  if (kind == "scan_passes") return {{"passes", explicit_passes(1)}};
  if (kind == "reprocess") return {{"scan_job_id", cell().scan_job}};
  return Json::object();
}

std::string job_kind(const std::string& name) { return name.rfind("scan_", 0) == 0 ? "scan" : name; }

void run(benchmark::State& state, const std::string& name, const Json& request) {
  const jobs::JobKind& kind = cell().cell.kind(job_kind(name));
  try {
    kind.validate(request);
  } catch (const std::exception& error) {
    state.SkipWithError((name + " refused: " + error.what()).c_str());
    return;
  }
  for (auto _ : state) kind.validate(request);
}

const char* const kKinds[] = {"calibrate_scanner",     "calibrate_tcp", "calibrate_turntable",
                              "calibrate_time_offset", "validate",      "scan_box",
                              "scan_box_wide",         "scan_passes",   "reprocess"};

}  // namespace

int main(int argc, char** argv) {
  for (const char* name : kKinds) {
    const std::string kind = name;
    benchmark::RegisterBenchmark((std::string("BM_ValidateLargest/") + kind).c_str(), [kind](benchmark::State& state) {
      run(state, kind, largest(kind));
    })->Unit(benchmark::kMillisecond);
    benchmark::RegisterBenchmark((std::string("BM_ValidateDefault/") + kind).c_str(), [kind](benchmark::State& state) {
      run(state, kind, smallest(kind));
    })->Unit(benchmark::kMillisecond);
  }
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
