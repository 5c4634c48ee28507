// scancell-tool calibrate-turntable: base_from_table from a turntable dataset (docs/calibration-formats.md).
#include <iostream>

#include "calib/calibration_dataset.h"
#include "calib/dataset_json.h"
#include "calib/turntable_calibration.h"
#include "tool/tool_arguments.h"

namespace scancell::tool {

int run_calibrate_turntable(const std::vector<std::string>& arguments) {
  const Arguments args(arguments,
                       {{"--output", "write the result to FILE (default: standard output)"},
                        {"--method", "joint (one adjustment of every view) or two-circle (the paper's construction)"},
                        {"--angle-offset-sigma-deg", "prior 1 sigma of each table angle's offset, in degrees"}},
                       {{"--estimate-angle-offsets", "estimate an offset per table angle (the drive's angle error)"}});
  if (args.positional().size() != 1) throw UsageError("expected one dataset file");
  const std::string method = args.value("--method").value_or("joint");
  if (method != "joint" && method != "two-circle") throw UsageError("--method is 'joint' or 'two-circle'");
  const calib::TurntableDataset dataset = calib::read_turntable_dataset(args.positional()[0]);
  calib::TurntableCalibrationOptions options;
  options.sphere_radius_mm = dataset.sphere_radius_mm;
  options.flange_from_scanner = dataset.flange_from_scanner;
  options.estimate_angle_offsets = args.flag("--estimate-angle-offsets");
  options.angle_offset_prior_sigma_deg = args.number("--angle-offset-sigma-deg", options.angle_offset_prior_sigma_deg);
  try {
    options.Check();
  } catch (const std::invalid_argument& error) {
    throw UsageError(error.what());
  }
  calib::TurntableCalibrationReport report;
  try {
    report = method == "joint" ? calib::calibrate_turntable_joint(dataset.observations, options)
                               : calib::calibrate_turntable_two_circles(dataset.observations, options);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());  // unusable data: exit 1 with the reason
  }
  nlohmann::json out;
  out["method"] = method;
  out["base_from_table"] = calib::pose_to_json(report.base_from_table);
  out["axis_direction_base"] = {report.axis_direction_base.x(), report.axis_direction_base.y(),
                                report.axis_direction_base.z()};
  out["axis_point_base_mm"] = {report.axis_point_base_mm.x(), report.axis_point_base_mm.y(),
                               report.axis_point_base_mm.z()};
  out["sphere_centers_at_zero_base_mm"] = nlohmann::json::array();
  for (const auto& c : report.sphere_centers_at_zero_base_mm)
    out["sphere_centers_at_zero_base_mm"].push_back({c.x(), c.y(), c.z()});
  if (!report.circle_centers_base_mm.empty()) {
    out["circle_centers_base_mm"] = nlohmann::json::array();
    for (const auto& c : report.circle_centers_base_mm) out["circle_centers_base_mm"].push_back({c.x(), c.y(), c.z()});
    out["circle_radii_mm"] = report.circle_radii_mm;
  }
  out["commanded_angles_deg"] = report.commanded_angles_deg;
  if (options.estimate_angle_offsets) out["angle_offsets_deg"] = report.angle_offsets_deg;
  out["rms_residual_mm"] = report.rms_residual_mm;
  out["num_points"] = report.num_points;
  std::cerr << "calibrate-turntable (" << method << "): axis (" << report.axis_direction_base.transpose() << "), RMS "
            << report.rms_residual_mm << " mm over " << report.num_points << " points\n";
  calib::write_json_file(args.value("--output").value_or("-"), out);
  return 0;
}

}  // namespace scancell::tool
