// scancell-tool fit-sphere: a sphere through a PLY or XYZ cloud (geometric fit, plain then Huber).
#include <iostream>

#include "calib/dataset_json.h"
#include "calib/sphere_fit.h"
#include "scan/point_cloud_io.h"
#include "tool/tool_arguments.h"

namespace scancell::tool {

int run_fit_sphere(const std::vector<std::string>& arguments) {
  const Arguments args(arguments, {{"--output", "write the result to FILE (default: standard output)"},
                                   {"--radius-mm", "the sphere's known radius in mm (default: fitted)"}});
  if (args.positional().size() != 1) throw UsageError("expected one cloud file (.ply or .xyz)");
  calib::SphereFitOptions options;
  if (args.value("--radius-mm")) options.known_radius_mm = args.number("--radius-mm", 0.0);
  try {
    options.Check();
  } catch (const std::invalid_argument& error) {
    throw UsageError(error.what());
  }
  const auto points = scan::read_point_cloud(args.positional()[0]);
  calib::SphereFitReport fit;
  try {
    fit = calib::fit_sphere(points, options);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());
  }
  const nlohmann::json out = {{"center_mm", {fit.center_mm.x(), fit.center_mm.y(), fit.center_mm.z()}},
                              {"radius_mm", fit.radius_mm},
                              {"radius_known", options.known_radius_mm.has_value()},
                              {"rms_residual_mm", fit.rms_residual_mm},
                              {"num_points", fit.num_points},
                              {"num_inliers", fit.num_inliers},
                              {"converged", fit.converged}};
  std::cerr << "fit-sphere: centre (" << fit.center_mm.transpose() << ") mm, radius " << fit.radius_mm << " mm, RMS "
            << fit.rms_residual_mm << " mm\n";
  calib::write_json_file(args.value("--output").value_or("-"), out);
  return 0;
}

}  // namespace scancell::tool
