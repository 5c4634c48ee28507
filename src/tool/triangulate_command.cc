// scancell-tool triangulate: stripe points (the CSV or JSON of `stripe`) + a scanner-calibration file ->
// scanner-frame points (mm), through the calibration's own undistortion and its laser plane.
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "calib/dataset_json.h"
#include "calib/scanner_calibration_file.h"
#include "optics/laser_plane.h"
#include "tool/output_file.h"
#include "tool/tool_arguments.h"

namespace scancell::tool {
namespace {

// Valid (u, v) points from the stripe command's CSV (columns found by header name) or JSON.
std::vector<Eigen::Vector2d> read_stripe_points(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  std::vector<Eigen::Vector2d> pixels;
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first != std::string::npos && text[first] == '{') {
    const auto json = nlohmann::json::parse(text);
    for (const auto& point : json.at("points")) {
      if (!point.value("valid", true)) continue;
      pixels.emplace_back(point.at("u_px").get<double>(), point.at("v_px").get<double>());
    }
    return pixels;
  }
  std::istringstream lines(text);
  std::string line;
  std::getline(lines, line);
  std::vector<std::string> header;
  for (std::istringstream cells(line); std::getline(cells, line, ',');) header.push_back(line);
  auto column = [&](const std::string& name) {
    for (size_t i = 0; i < header.size(); ++i) {
      if (header[i] == name) return static_cast<int>(i);
    }
    return -1;
  };
  const int u = column("u_px"), v = column("v_px"), valid = column("valid");
  if (u < 0 || v < 0) throw std::runtime_error(path + ": the CSV header needs u_px and v_px columns");
  int line_number = 1;
  while (std::getline(lines, line)) {
    ++line_number;
    if (line.empty()) continue;
    std::vector<std::string> cells;
    for (std::istringstream row(line); std::getline(row, line, ',');) cells.push_back(line);
    if (static_cast<int>(cells.size()) <= std::max({u, v, valid})) {
      throw std::runtime_error(path + ":" + std::to_string(line_number) + ": too few columns");
    }
    if (valid >= 0 && cells[valid] == "0") continue;
    try {
      pixels.emplace_back(std::stod(cells[u]), std::stod(cells[v]));
    } catch (const std::exception&) {
      throw std::runtime_error(path + ":" + std::to_string(line_number) + ": not a number");
    }
  }
  return pixels;
}

}  // namespace

int run_triangulate(const std::vector<std::string>& arguments) {
  const Arguments args(arguments, {{"--calibration", "the scanner calibration file"},
                                   {"--output", "write the result to FILE (default: standard output)"},
                                   {"--format", "csv or json"}});
  if (args.positional().size() != 1) throw UsageError("expected one stripe-points file (CSV or JSON)");
  const std::string format = args.value("--format").value_or("csv");
  if (format != "csv" && format != "json") throw UsageError("--format is csv or json");
  const calib::ScannerCalibration calibration = calib::read_scanner_calibration(args.required("--calibration"));
  const auto pixels = read_stripe_points(args.positional()[0]);
  std::vector<Eigen::Vector3d> points;
  for (const auto& pixel : pixels) {
    if (const auto point = optics::triangulate(*calibration.camera, calibration.laser_plane, pixel))
      points.push_back(*point);
  }
  std::cerr << "triangulate: " << points.size() << " of " << pixels.size() << " stripe points\n";
  const std::string output = args.value("--output").value_or("-");
  if (format == "json") {
    calib::write_json_file(
        output,
        {{"format", "scancell.scanner_points"}, {"frame", "scanner"}, {"points_mm", calib::points_to_json(points)}});
    return 0;
  }
  std::ostringstream csv;
  csv.precision(10);
  csv << "x_mm,y_mm,z_mm\n";
  for (const auto& point : points) csv << point.x() << "," << point.y() << "," << point.z() << "\n";
  write_text_output(output, csv.str());
  return 0;
}

}  // namespace scancell::tool
