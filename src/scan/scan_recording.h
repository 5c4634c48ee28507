#pragma once
// Recorded scans on file and the cell calibration files, for `scancell-tool reconstruct` (formats in
// docs/calibration-formats.md). Two recording formats are read:
//  - JSON: {profiles: [{time_s, table_angle_deg, flange_pose?, points: [[x,y,z], …] | stripe: [[u,v], …]}],
//    pose_stream?: [{time_s, x, y, z, qw, qx, qy, qz}]};
//  - the daemon's JSON-lines recording (src/jobs): a header line, then {"profile": {time_s, table_angle_deg,
//    stripe, base_from_flange?}} and {"pose": {time_s, x, …}} lines.
// Profiles of sub-pixel stripe points are triangulated through a scanner calibration (calib's
// scanner-calibration file, optics::triangulate) into scanner-frame points.
// Calibration files: JSON objects holding any of flange_from_scanner, base_from_table (poses) and
// camera_to_robot_time_offset_s; calibrate-tcp and calibrate-turntable write them.

#include <string>
#include <vector>

#include "calib/scanner_calibration_file.h"
#include "scan/cell_chain.h"

namespace scancell::scan {

struct ScanRecording {
  std::vector<RecordedProfile> profiles;
  std::vector<geometry::TimedPose> pose_stream;  // sorted by time
};

// Throws std::runtime_error naming the bad element. read_scan_recording reads either format.
ScanRecording parse_scan_recording(const std::string& json_text);
ScanRecording read_scan_recording(const std::string& path);
std::string scan_recording_to_json(const ScanRecording& recording);

// True when some profile holds stripe pixels (it needs triangulate_recording).
bool recording_needs_triangulation(const ScanRecording& recording);
// Triangulates every profile's stripe pixels into points_scanner_mm (pixels whose ray misses the laser plane
// are dropped); returns how many were dropped.
std::size_t triangulate_recording(const calib::ScannerCalibration& scanner, ScanRecording* recording);

// Reads the calibration files in order (a later file's keys override an earlier one's). Needs
// flange_from_scanner from one of them; base_from_table defaults to identity, which is refused later when a
// profile has a non-zero table angle (see reconstruct_recording).
struct CellCalibrationFiles {
  CellCalibration calibration;
  bool has_base_from_table = false;
};
CellCalibrationFiles read_cell_calibration(const std::vector<std::string>& paths);

// reconstruct() on a recording, refusing (std::runtime_error) non-zero table angles without base_from_table.
ReconstructionReport reconstruct_recording(const ScanRecording& recording, const CellCalibrationFiles& calibration,
                                           const ReconstructionOptions& options);

}  // namespace scancell::scan
