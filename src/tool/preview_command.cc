// scancell-tool preview: a cloud file rendered as the daemon's scan preview (src/report), coloured by height,
// or by the distance to a known sphere (a certified ball, or the simulator's truth).
#include <iostream>
#include <sstream>

#include "report/scan_preview_picture.h"
#include "scan/point_cloud_io.h"
#include "tool/tool_arguments.h"

namespace scancell::tool {
namespace {

geometry::Vector3 parse_point(const std::string& text, const char* option) {
  std::stringstream stream(text);
  geometry::Vector3 p;
  char comma1 = 0, comma2 = 0;
  if (!(stream >> p.x() >> comma1 >> p.y() >> comma2 >> p.z()) || comma1 != ',' || comma2 != ',' || !p.allFinite()) {
    throw UsageError(std::string(option) + " must be X,Y,Z in mm, got \"" + text + "\"");
  }
  return p;
}

}  // namespace

int run_preview(const std::vector<std::string>& arguments) {
  const Arguments args(arguments, {{"--output", "the picture to write (PNG)"},
                                   {"--title", "the picture's title"},
                                   {"--frame", "the name of the cloud's frame, shown on the axes"},
                                   {"--sphere-center", "X,Y,Z of a sphere in mm: colour by distance to it"},
                                   {"--sphere-radius-mm", "that sphere's radius in mm"}});
  if (args.positional().size() != 1) throw UsageError("expected one cloud file (.ply or .xyz)");
  const std::string output = args.required("--output");
  report::ScanPreviewData data;
  data.points_mm = scan::read_point_cloud(args.positional()[0]);
  data.title = args.value("--title").value_or(args.positional()[0]);
  data.frame = args.value("--frame").value_or("base");
  if (args.value("--sphere-center") || args.value("--sphere-radius-mm")) {
    const geometry::Vector3 centre = parse_point(args.required("--sphere-center"), "--sphere-center");
    const double radius_mm = args.number("--sphere-radius-mm", 0.0);
    if (!(radius_mm > 0.0)) throw UsageError("--sphere-radius-mm must be positive");
    double sum = 0.0;
    for (const auto& p : data.points_mm) {
      data.distance_to_truth_mm.push_back((p - centre).norm() - radius_mm);
      sum += data.distance_to_truth_mm.back() * data.distance_to_truth_mm.back();
    }
    const double rms = data.points_mm.empty() ? 0.0 : std::sqrt(sum / data.points_mm.size());
    std::ostringstream line;
    line << "coloured by |distance| to the sphere of radius " << radius_mm << " mm (RMS " << rms << " mm)";
    data.summary_lines.push_back(line.str());
  } else {
    data.summary_lines.push_back("coloured by height (z)");
  }
  report::write_picture(output, report::render_scan_preview(data));
  std::cerr << "preview: " << data.points_mm.size() << " points -> " << output << "\n";
  return 0;
}

}  // namespace scancell::tool
