#pragma once
// A cell for the jobs' request checks without devices or hours: the config of the simulated cell and its
// scene's true calibrations (scanner, TCP, turntable), stored and active. Validation touches no device, so
// the job kinds are built on empty CellDevices. Used by job_validation_bounds_test and the validation
// benchmark (bench/job_validation_bench.cc).

#include <memory>

#include "jobs/calibration_jobs.h"
#include "jobs/cell_devices.h"
#include "jobs/safety_limits.h"
#include "jobs/scan_jobs.h"
#include "simulators/scene_config.h"
#include "store/cell_store.h"

namespace scancell::jobs::test_cell {

// The cell of config/simulated-cell.json, the safety limits of its defaults.
CellSetup simulated_cell_setup();
simulators::SceneConfig simulated_scene();

// Stores the scene's true scanner, TCP and turntable calibrations, each active.
void store_truth_calibrations(store::CellStore& store, const simulators::SceneConfig& scene);

// Every job kind of the daemon on `store`, with no devices behind them (validation only).
struct ValidationCell {
  explicit ValidationCell(store::CellStore& store);
  CellDevices devices;
  SafetyLimits safety;
  CellSetup setup;
  std::unique_ptr<JobKind> calibrate_scanner, calibrate_tcp, calibrate_turntable, calibrate_time_offset, validate, scan,
      reprocess;
  // By its name ("scan", …).
  const JobKind& kind(const std::string& name) const;
};

}  // namespace scancell::jobs::test_cell
