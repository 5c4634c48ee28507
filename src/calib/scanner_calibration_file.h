#pragma once
// The scanner-calibration file (JSON): every parameter of the camera model, the laser plane and the stage
// direction, the residual statistics, the DLT-only result beside them, and the data the calibration came
// from (each image's source, stage position and its hole or stripe points), so it can be recomputed.
//
//   {"format": "scancell.scanner_calibration", "version": 1,
//    "camera": {"model": "dlt"|"opencv", "image_size": [w, h], "fx_px", "fy_px", "cx_px", "cy_px", "skew",
//               "distortion": {"k1", "k2", "k3", "p1", "p2"},  (dlt: pixel units, paper eq. 8)
//               "camera_from_scanner": {"rotation": [[3x3]], "translation_mm": [3]},
//               "dlt_matrix": [[L1..L4], [L5..L8], [L9, L10, L11, 1]]},   (dlt only)
//    "laser_plane": {"a", "b", "c", "d"}, "stage_direction": [3], "target_flipped",
//    "residuals": {...}, "dlt_only": {...}, "solver": {...}, "data": {...},
//    "uncertainty_1sigma": {"fx_px", "fy_px", "cx_px", "cy_px", "stage_tilt_rad"}}  (when estimated)
// Unknown keys are ignored on reading; a missing or malformed required key is a clear error.

#include <memory>
#include <string>
#include <vector>

#include "calib/scanner_calibration.h"

namespace scancell::calib {

std::string scanner_calibration_to_json(const ScannerCalibrationReport& report, const std::vector<TargetView>& targets,
                                        const std::vector<LaserView>& lasers, const ScannerCalibrationOptions& options);
// Writes atomically (a temporary file renamed over `path`); throws std::runtime_error on I/O failure.
void write_scanner_calibration(const std::string& path, const ScannerCalibrationReport& report,
                               const std::vector<TargetView>& targets, const std::vector<LaserView>& lasers,
                               const ScannerCalibrationOptions& options);

struct ScannerCalibration {
  std::unique_ptr<optics::CameraModel> camera;
  optics::LaserPlane laser_plane;
  Eigen::Vector3d stage_direction = Eigen::Vector3d::UnitZ();
};

// Throws std::invalid_argument (malformed content) or std::runtime_error (unreadable file).
ScannerCalibration scanner_calibration_from_json(const std::string& text);
ScannerCalibration read_scanner_calibration(const std::string& path);

}  // namespace scancell::calib
