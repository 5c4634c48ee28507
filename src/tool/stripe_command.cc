// scancell-tool stripe: an image -> its laser stripe points (one per row or column), as CSV or JSON.
#include <cmath>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "calib/dataset_json.h"
#include "optics/stripe_extractor.h"
#include "tool/image_file.h"
#include "tool/output_file.h"
#include "tool/tool_arguments.h"

namespace scancell::tool {

// The stripe options from command-line values (shared with calibrate-scanner's "stripe" JSON keys).
optics::StripeExtractorOptions stripe_options_from_json(const nlohmann::json& json);

optics::StripeExtractorOptions stripe_options_from_json(const nlohmann::json& json) {
  optics::StripeExtractorOptions options;
  if (!json.is_object()) return options;
  if (json.contains("scan")) {
    const std::string scan = json.at("scan").get<std::string>();
    if (scan != "row" && scan != "column") throw std::invalid_argument("stripe scan must be \"row\" or \"column\"");
    options.scan = scan == "row" ? optics::StripeScan::kPerRow : optics::StripeScan::kPerColumn;
  }
  if (json.contains("roi")) {
    const auto& roi = json.at("roi");
    options.roi = {roi.at(0).get<int>(), roi.at(1).get<int>(), roi.at(2).get<int>(), roi.at(3).get<int>()};
  }
  options.window_half_width_px = json.value("window_half_width_px", options.window_half_width_px);
  options.background_samples = json.value("background_samples", options.background_samples);
  options.min_peak_height = json.value("min_peak_height", options.min_peak_height);
  options.double_peak_ratio = json.value("double_peak_ratio", options.double_peak_ratio);
  options.min_width_px = json.value("min_width_px", options.min_width_px);
  options.max_width_px = json.value("max_width_px", options.max_width_px);
  options.saturation_level = json.value("saturation_level", options.saturation_level);
  options.mono16_scale = json.value("mono16_scale", options.mono16_scale);
  // A scale given is the user's word on the bit depth: no detection (unless asked for explicitly).
  options.mono16_detect_depth = json.value("mono16_detect_depth", !json.contains("mono16_scale"));
  options.Check();
  return options;
}

int run_stripe(const std::vector<std::string>& arguments) {
  const Arguments args(arguments,
                       {{"--output", "write the result to FILE (default: standard output)"},
                        {"--format", "csv or json"},
                        {"--roi", "x,y,width,height of the region to search, in pixels"},
                        {"--window", "half width in pixels of the window around each peak"},
                        {"--min-height", "the least peak height above the background, in DN"},
                        {"--mono16-scale", "divide Mono16 pixels by this (default: from the detected depth)"}},
                       {{"--per-column", "the stripe runs along the rows: search each column"},
                        {"--all", "also list the rejected lines and why"}});
  if (args.positional().size() != 1) throw UsageError("expected one image file");
  const std::string format = args.value("--format").value_or("csv");
  if (format != "csv" && format != "json") throw UsageError("--format is csv or json");
  nlohmann::json settings = nlohmann::json::object();
  if (args.flag("--per-column")) settings["scan"] = "column";
  if (auto roi = args.value("--roi")) {
    int x = 0, y = 0, w = 0, h = 0;
    char c1 = 0, c2 = 0, c3 = 0;
    std::istringstream in(*roi);
    if (!(in >> x >> c1 >> y >> c2 >> w >> c3 >> h) || c1 != ',' || c2 != ',' || c3 != ',') {
      throw UsageError("--roi takes x,y,width,height");
    }
    settings["roi"] = {x, y, w, h};
  }
  if (args.value("--window")) settings["window_half_width_px"] = static_cast<int>(args.number("--window", 7));
  if (args.value("--min-height")) settings["min_peak_height"] = args.number("--min-height", 16.0);
  if (args.value("--mono16-scale")) settings["mono16_scale"] = args.number("--mono16-scale", 256.0);
  optics::StripeExtractorOptions options;
  try {
    options = stripe_options_from_json(settings);
  } catch (const std::exception& error) {
    throw UsageError(error.what());
  }

  const std::string& path = args.positional()[0];
  const ImageFile image = read_image_file(path);
  optics::StripeExtractor extractor(options);
  std::vector<optics::StripePoint> points;
  extractor.extract(image.view, points);  // std::invalid_argument (ROI outside the image) -> exit 1
  const bool all = args.flag("--all");
  int valid = 0;
  for (const auto& point : points) valid += point.valid;
  std::cerr << "stripe: " << valid << " of " << points.size() << " lines with a valid point\n";
  const auto& depth = extractor.mono16_depth();
  if (image.view.format == optics::PixelFormat::kMono16 && options.mono16_detect_depth && depth.bits < 16) {
    std::cerr << "stripe: Mono16 image with " << depth.bits << "-bit data in its "
              << (depth.high_aligned ? "high" : "low") << " bits: thresholds scaled by " << depth.scale
              << " (give --mono16-scale to set it yourself)\n";
  }

  const std::string output = args.value("--output").value_or("-");
  if (format == "json") {
    nlohmann::json list = nlohmann::json::array();
    for (const auto& point : points) {
      if (!all && !point.valid) continue;
      nlohmann::json entry = {{"u_px", point.u_px},         {"v_px", point.v_px},   {"peak_height", point.peak_height},
                              {"width_px", point.width_px}, {"valid", point.valid}, {"saturated", point.saturated}};
      if (!point.valid) entry["rejection"] = optics::to_string(point.rejection);
      list.push_back(entry);
    }
    calib::write_json_file(output, {{"format", "scancell.stripe_points"}, {"image", path}, {"points", list}});
    return 0;
  }
  std::ostringstream csv;
  csv.precision(9);
  csv << "u_px,v_px,peak_height,width_px,valid,saturated,rejection\n";
  for (const auto& point : points) {
    if (!all && !point.valid) continue;
    csv << point.u_px << "," << point.v_px << "," << point.peak_height << "," << point.width_px << ","
        << (point.valid ? 1 : 0) << "," << (point.saturated ? 1 : 0) << "," << optics::to_string(point.rejection)
        << "\n";
  }
  write_text_output(output, csv.str());
  return 0;
}

}  // namespace scancell::tool
