// scancell-tool reconstruct: recorded profiles + calibration → cloud (equation 15, docs/calibration-formats.md).
#include <iostream>

#include "scan/point_cloud_io.h"
#include "scan/scan_recording.h"
#include "tool/tool_arguments.h"

namespace scancell::tool {

int run_reconstruct(const std::vector<std::string>& arguments) {
  const Arguments args(
      arguments,
      {{"--tcp", "the TCP calibration (flange_from_scanner) file"},
       {"--turntable", "the turntable calibration file (needed for --frame table)"},
       {"--scanner", "the scanner calibration, for recordings of stripe pixels"},
       {"--output", "the cloud to write (.ply, .xyz or .pcd)"},
       {"--frame", "base or table: the frame of the cloud"},
       {"--time-offset-s", "camera-to-robot time offset in s (default: the calibration files')"},
       {"--max-pose-gap-s",
        "leave out a profile whose robot poses around it are further apart than this, in s (default 0.05)"}});
  if (args.positional().size() != 1) throw UsageError("expected one recording file");
  const std::string output = args.required("--output");
  scan::ReconstructionOptions options;
  try {
    options.frame = scan::output_frame_from_string(args.value("--frame").value_or("base"));
    scan::cloud_format_from_path(output);
  } catch (const std::invalid_argument& error) {
    throw UsageError(error.what());
  }
  options.max_pose_gap_s = args.number("--max-pose-gap-s", options.max_pose_gap_s);
  std::vector<std::string> calibration_paths = {args.required("--tcp")};
  if (args.value("--turntable")) calibration_paths.push_back(*args.value("--turntable"));
  scan::CellCalibrationFiles calibration = scan::read_cell_calibration(calibration_paths);
  if (args.value("--time-offset-s")) {
    calibration.calibration.camera_to_robot_time_offset_s = args.number("--time-offset-s", 0.0);
  }
  scan::ScanRecording recording = scan::read_scan_recording(args.positional()[0]);
  if (scan::recording_needs_triangulation(recording)) {
    if (!args.value("--scanner")) {
      throw std::runtime_error("the recording holds stripe pixels: give the scanner calibration with --scanner FILE");
    }
    const calib::ScannerCalibration scanner = calib::read_scanner_calibration(*args.value("--scanner"));
    const std::size_t missed = scan::triangulate_recording(scanner, &recording);
    if (missed) std::cerr << "reconstruct: " << missed << " stripe pixels miss the laser plane, dropped\n";
  }
  const scan::ReconstructionReport report = scan::reconstruct_recording(recording, calibration, options);
  scan::write_point_cloud(output, report.points_mm);
  std::cerr << "reconstruct: " << report.points_mm.size() << " points from " << report.profiles_used << " profiles in '"
            << scan::to_string(options.frame) << "'";
  if (!report.skipped_profiles.empty()) {
    std::cerr << "; " << report.skipped_profiles.size() << " profiles skipped (no flange pose at their time)";
  }
  std::cerr << "\n";
  return report.profiles_used > 0 ? 0 : 1;
}

}  // namespace scancell::tool
