#pragma once
// The cell's measuring jobs (issue 7):
//  - scan: an explicit plan (passes: table angle, start and end flange poses, speed) or one planned from a
//    bounding box on the table (scan::plan_scan), stop-and-go or continuous. Frames go through
//    scan::ProfilePipeline into a binary PLY written as it goes; the raw profiles (sub-pixel stripe points,
//    times, poses, table angles) are recorded for `reprocess`.
//  - validate: the paper's merged sphere (0°, 120°, 240°, d_system) and the ball-bar length error.
//  - reprocess: a scan's recorded profiles through other calibrations, no hardware.

#include <memory>

#include "jobs/cell_operations.h"

namespace scancell::jobs {

std::unique_ptr<JobKind> make_scan_job(CellContext cell, store::CellStore& store);
std::unique_ptr<JobKind> make_validate_job(CellContext cell, store::CellStore& store);
std::unique_ptr<JobKind> make_reprocess_job(store::CellStore& store);

// The recording of a scan: scan::ScanRecordingWriter / read_scan_recording (scan/scan_recording.h).

}  // namespace scancell::jobs
