#pragma once
// Recorded scans on file and the cell calibration files, for `scancell-tool reconstruct` (formats in
// docs/calibration-formats.md).
//  - A recording: {profiles: [{time_s, table_angle_deg, flange_pose?, points: [[x,y,z], …]}],
//    pose_stream?: [{time_s, x, y, z, qw, qx, qy, qz}]}. The points are in the scanner frame: profiles of
//    sub-pixel image points would need the scanner calibration's triangulation (src/optics), which has no file
//    format yet; such a profile ("image_points") is refused with that reason.
//  - Calibration files: JSON objects holding any of flange_from_scanner, base_from_table (poses) and
//    camera_to_robot_time_offset_s; calibrate-tcp and calibrate-turntable write them.

#include <string>
#include <vector>

#include "scan/cell_chain.h"

namespace scancell::scan {

struct ScanRecording {
  std::vector<RecordedProfile> profiles;
  std::vector<geometry::TimedPose> pose_stream;  // sorted by time
};

// Throws std::runtime_error naming the bad element.
ScanRecording parse_scan_recording(const std::string& json_text);
ScanRecording read_scan_recording(const std::string& path);
std::string scan_recording_to_json(const ScanRecording& recording);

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
