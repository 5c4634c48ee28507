#include "scan/cell_chain.h"

#include <cmath>
#include <stdexcept>

namespace scancell::scan {

namespace {

void check_rigid(const Isometry3& transform, const char* name) {
  if (!transform.matrix().allFinite() || !geometry::is_proper_rotation(transform.linear(), 1e-6)) {
    throw std::invalid_argument(std::string("cell calibration: ") + name + " is not a finite proper rigid transform");
  }
}

}  // namespace

void CellCalibration::Check() const {
  check_rigid(flange_from_scanner, "flange_from_scanner");
  check_rigid(base_from_table, "base_from_table");
  if (!std::isfinite(camera_to_robot_time_offset_s)) {
    throw std::invalid_argument("cell calibration: camera_to_robot_time_offset_s is not finite");
  }
}

OutputFrame output_frame_from_string(const std::string& name) {
  if (name == "base") return OutputFrame::kBaseAtZero;
  if (name == "table") return OutputFrame::kTable;
  throw std::invalid_argument("output frame must be 'base' or 'table', not '" + name + "'");
}

const char* to_string(OutputFrame frame) { return frame == OutputFrame::kTable ? "table" : "base"; }

Isometry3 output_from_scanner(const CellCalibration& calibration, const Isometry3& base_from_flange,
                              double table_angle_rad, OutputFrame frame) {
  // Equation (15): table_at_zero_from_scanner = Rz(−θ) · table_from_base · base_from_flange · X.
  const Isometry3 table_from_scanner =
      geometry::base_from_turned_table(calibration.base_from_table, table_angle_rad).inverse() * base_from_flange *
      calibration.flange_from_scanner;
  return frame == OutputFrame::kTable ? table_from_scanner : calibration.base_from_table * table_from_scanner;
}

void ReconstructionOptions::Check() const {
  if (!(max_pose_gap_s > 0.0)) throw std::invalid_argument("reconstruction: max_pose_gap_s must be > 0");
}

std::optional<Isometry3> flange_pose_of(const RecordedProfile& profile,
                                        const std::vector<geometry::TimedPose>& pose_stream,
                                        const CellCalibration& calibration, double max_pose_gap_s) {
  if (profile.base_from_flange) return profile.base_from_flange;
  return geometry::interpolate_pose_at(
      pose_stream, profile.mid_exposure_time_s - calibration.camera_to_robot_time_offset_s, max_pose_gap_s);
}

ReconstructionReport reconstruct(const std::vector<RecordedProfile>& profiles,
                                 const std::vector<geometry::TimedPose>& pose_stream,
                                 const CellCalibration& calibration, const ReconstructionOptions& options) {
  calibration.Check();
  options.Check();
  ReconstructionReport report;
  for (std::size_t i = 0; i < profiles.size(); ++i) {
    const auto& profile = profiles[i];
    if (!std::isfinite(profile.mid_exposure_time_s) || !std::isfinite(profile.table_angle_rad)) {
      throw std::invalid_argument("reconstruction: profile " + std::to_string(i) + " has a non-finite time or angle");
    }
    const std::optional<Isometry3> base_from_flange =
        flange_pose_of(profile, pose_stream, calibration, options.max_pose_gap_s);
    if (!base_from_flange) {
      report.skipped_profiles.push_back(i);
      continue;
    }
    const Isometry3 transform =
        output_from_scanner(calibration, *base_from_flange, profile.table_angle_rad, options.frame);
    for (const auto& p : profile.points_scanner_mm) report.points_mm.push_back(transform * p);
    ++report.profiles_used;
  }
  return report;
}

}  // namespace scancell::scan
