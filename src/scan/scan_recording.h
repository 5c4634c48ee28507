#pragma once
// Recorded scans on file and the cell calibration files, for `scancell-tool reconstruct` (formats in
// docs/calibration-formats.md). Two recording formats are read:
//  - JSON: {profiles: [{time_s, table_angle_deg, flange_pose?, points: [[x,y,z], …] | stripe: [[u,v], …]}],
//    pose_stream?: [{time_s, x, y, z, qw, qx, qy, qz}]};
//  - the daemon's JSON-lines recording, written by ScanRecordingWriter below (its one owner; the scan and
//    reprocess jobs use it): a header line {"format": "scancell.scan_recording", "version": 2, …}, then
//    {"profile": {time_s, table_angle_deg, stripe, base_from_flange?}} and {"pose": {time_s, x, …}} lines.
//    base_from_flange is the pose measured at the frame (stop-and-go); a continuous scan's profiles have none
//    and take theirs from the pose lines, so reading the file under another time offset looks them up anew.
//    Version 1 also wrote the looked-up pose on continuous profiles: a version-1 file with pose lines is read
//    with every profile's pose taken from the stream (as the daemon's reprocess job read it then).
// Profiles of sub-pixel stripe points are triangulated through a scanner calibration (calib's
// scanner-calibration file, optics::triangulate) into scanner-frame points.
// Calibration files: JSON objects holding any of flange_from_scanner, base_from_table (poses) and
// camera_to_robot_time_offset_s; calibrate-tcp and calibrate-turntable write them.

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "calib/scanner_calibration_file.h"
#include "scan/cell_chain.h"

namespace scancell::scan {

struct ScanRecording {
  std::vector<RecordedProfile> profiles;
  std::vector<geometry::TimedPose> pose_stream;  // sorted by time
  // The daemon's recording ended in half a line (an unclean stop while it was written); that line is left out.
  bool cut_short = false;
};

inline constexpr const char* kScanRecordingFormat = "scancell.scan_recording";
inline constexpr int kScanRecordingVersion = 2;

// Writes the daemon's JSON-lines recording (above) as a scan runs: memory does not grow with the scan.
// Every method throws std::runtime_error naming the file on a write error.
class ScanRecordingWriter {
 public:
  // Creates `path` and writes the header: `header`'s keys with format and version.
  ScanRecordingWriter(const std::filesystem::path& path, const nlohmann::json& header);
  // measured_base_from_flange: the flange pose read at this frame (stop-and-go), or nothing when the pose
  // comes from the pose stream (continuous).
  void add_profile(double mid_exposure_time_s, double table_angle_rad,
                   const std::vector<Eigen::Vector2f>& stripe_pixels,
                   const std::optional<Isometry3>& measured_base_from_flange);
  // Samples at or before the last one written are skipped (passes hand over overlapping windows).
  void add_pose(const geometry::TimedPose& sample);
  void flush();
  void close();

 private:
  void check() const;
  std::filesystem::path path_;
  std::ofstream file_;
  std::optional<double> last_pose_time_s_;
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
