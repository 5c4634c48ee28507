// scancell-tool calibrate-scanner: an image set of the hole-grid block (target images) and of the laser on
// it (laser images) at known stage positions -> the scanner-calibration file (calib/scanner_calibration_file.h).
//
// The dataset JSON lists the images (paths relative to the JSON file):
//   {"images": [{"file": "t_-12.png", "kind": "target", "stage_position_mm": -12},
//               {"file": "l_-12.png", "kind": "laser", "stage_position_mm": -12}, ...],
//    "hole_pitch_mm": 4, "model": "dlt" | "opencv", "flip_left_handed_target": false,
//    "refine_stage_direction": true, "stage_direction_prior_rad": 0,
//    "target": {"dark_holes": true, "x_axis_in_image": [1, 0], "y_axis_in_image": [0, 1],
//               "anchor_pixel": [u, v], "anchor_column": 0, "anchor_row": 0, "threshold": 0},
//    "stripe": {"scan": "row", "roi": [x, y, w, h], "min_peak_height": 16, ...}}
// The chessboard path instead: "target_kind": "chessboard", "chessboard": {"inner_columns": 9,
// "inner_rows": 6, "square_mm": 4}, and images {"file": "b1.png", "kind": "chessboard", "laser_file":
// "b1_laser.png"} (freehand board poses with different tilts; the laser image at the same pose, optional).
#include <filesystem>
#include <iostream>
#include <nlohmann/json.hpp>

#include "calib/chessboard_scanner_calibration.h"
#include "calib/dataset_json.h"
#include "calib/scanner_calibration.h"
#include "calib/scanner_calibration_file.h"
#include "optics/chessboard_detector.h"
#include "optics/hole_grid_detector.h"
#include "optics/stripe_extractor.h"
#include "tool/image_file.h"
#include "tool/tool_arguments.h"

namespace scancell::tool {

optics::StripeExtractorOptions stripe_options_from_json(const nlohmann::json& json);

namespace {

Eigen::Vector2d vector2(const nlohmann::json& value, const char* key) {
  if (!value.is_array() || value.size() != 2) throw std::invalid_argument(std::string(key) + " must be [x, y]");
  return {value[0].get<double>(), value[1].get<double>()};
}

optics::HoleGridDetectorOptions target_options_from_json(const nlohmann::json& json) {
  optics::HoleGridDetectorOptions options;
  if (!json.is_object()) return options;
  options.dark_holes = json.value("dark_holes", options.dark_holes);
  options.threshold = json.value("threshold", options.threshold);
  options.min_area_px = json.value("min_area_px", options.min_area_px);
  options.area_ratio = json.value("area_ratio", options.area_ratio);
  if (json.contains("x_axis_in_image"))
    options.x_axis_in_image = vector2(json.at("x_axis_in_image"), "x_axis_in_image");
  if (json.contains("y_axis_in_image"))
    options.y_axis_in_image = vector2(json.at("y_axis_in_image"), "y_axis_in_image");
  if (json.contains("anchor_pixel")) options.anchor_pixel = vector2(json.at("anchor_pixel"), "anchor_pixel");
  options.anchor_column = json.value("anchor_column", options.anchor_column);
  options.anchor_row = json.value("anchor_row", options.anchor_row);
  options.Check();
  return options;
}

std::vector<Eigen::Vector2d> valid_stripe_pixels(optics::StripeExtractor& extractor, const optics::ImageView& image) {
  std::vector<optics::StripePoint> points;
  extractor.extract(image, points);
  std::vector<Eigen::Vector2d> pixels;
  for (const auto& point : points) {
    if (point.valid) pixels.emplace_back(point.u_px, point.v_px);
  }
  return pixels;
}

void write_report(const calib::ScannerCalibrationReport& report, const std::vector<calib::TargetView>& targets,
                  const std::vector<calib::LaserView>& lasers, const calib::ScannerCalibrationOptions& options,
                  const std::string& output) {
  const auto& k = report.camera->intrinsics();
  std::cerr << "calibrate-scanner: fx " << k.fx_px << " fy " << k.fy_px << " x0 " << k.cx_px << " y0 " << k.cy_px
            << " px, reprojection RMS " << report.reprojection.rms_px << " px";
  if (report.dlt_camera) std::cerr << " (DLT only " << report.dlt_reprojection.rms_px << ")";
  std::cerr << ", d_n " << report.laser.d_n_mm << " mm, d_z " << report.laser.d_z_mm << " mm\n";
  if (output == "-") {
    std::cout << calib::scanner_calibration_to_json(report, targets, lasers, options) << "\n";
  } else {
    calib::write_scanner_calibration(output, report, targets, lasers, options);
  }
}

// The chessboard path (calib/chessboard_scanner_calibration.h).
int calibrate_with_chessboard(const nlohmann::json& dataset, const std::filesystem::path& base,
                              optics::StripeExtractor& extractor, const std::string& output) {
  const nlohmann::json board = dataset.value("chessboard", nlohmann::json::object());
  calib::ChessboardCalibrationOptions options;
  options.inner_columns = board.value("inner_columns", options.inner_columns);
  options.inner_rows = board.value("inner_rows", options.inner_rows);
  options.square_mm = board.value("square_mm", options.square_mm);
  options.Check();
  optics::ChessboardOptions detector;
  detector.inner_columns = options.inner_columns;
  detector.inner_rows = options.inner_rows;
  std::vector<calib::ChessboardView> views;
  optics::ImageSize image_size;
  for (const auto& entry : dataset.at("images")) {
    const std::string file = entry.at("file").get<std::string>();
    if (entry.value("kind", "chessboard") != "chessboard") {
      throw std::runtime_error("image " + file + ": the chessboard path takes kind \"chessboard\" only");
    }
    const ImageFile image = read_image_file((base / file).string());
    image_size = {image.view.width_px, image.view.height_px};
    const auto corners = optics::detect_chessboard(image.view, detector);
    if (!corners) {
      std::cerr << "calibrate-scanner: " << file << ": no whole chessboard found, skipped\n";
      continue;
    }
    calib::ChessboardView view;
    view.corners = *corners;
    view.source = file;
    if (entry.contains("laser_file")) {
      const std::string laser_file = entry.at("laser_file").get<std::string>();
      view.stripe_pixels = valid_stripe_pixels(extractor, read_image_file((base / laser_file).string()).view);
    }
    std::cerr << "calibrate-scanner: " << file << ": board found, " << view.stripe_pixels.size() << " stripe points\n";
    views.push_back(view);
  }
  calib::ScannerCalibrationReport report;
  try {
    report = calib::calibrate_scanner_chessboard(views, image_size, options);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());
  }
  calib::ScannerCalibrationOptions file_options;
  file_options.model = calib::CameraModelKind::kOpenCv;
  file_options.hole_pitch_mm = options.square_mm;
  write_report(report, {}, {}, file_options, output);
  return 0;
}

}  // namespace

int run_calibrate_scanner(const std::vector<std::string>& arguments) {
  const Arguments args(arguments, {{"--output", "write the result to FILE (default: standard output)"},
                                   {"--model", "camera model: dlt (the paper's) or opencv (default: the dataset's)"}});
  if (args.positional().size() != 1) throw UsageError("expected one dataset JSON file");
  const std::filesystem::path dataset_path = args.positional()[0];
  const nlohmann::json dataset = calib::read_json_file(dataset_path.string());
  const std::filesystem::path base = dataset_path.parent_path();

  calib::ScannerCalibrationOptions options;
  optics::HoleGridDetectorOptions target_options;
  optics::StripeExtractorOptions stripe_options;
  try {
    options.model = calib::camera_model_kind_from_string(args.value("--model").value_or(dataset.value("model", "dlt")));
    options.hole_pitch_mm = dataset.value("hole_pitch_mm", options.hole_pitch_mm);
    options.flip_left_handed_target = dataset.value("flip_left_handed_target", false);
    options.refine_stage_direction = dataset.value("refine_stage_direction", options.refine_stage_direction);
    options.stage_direction_prior_rad = dataset.value("stage_direction_prior_rad", options.stage_direction_prior_rad);
    options.Check();
    target_options = target_options_from_json(dataset.value("target", nlohmann::json::object()));
    stripe_options = stripe_options_from_json(dataset.value("stripe", nlohmann::json::object()));
  } catch (const nlohmann::json::exception& error) {
    throw std::runtime_error(std::string("dataset: ") + error.what());
  }
  if (!dataset.contains("images") || !dataset.at("images").is_array() || dataset.at("images").empty()) {
    throw std::runtime_error("dataset: \"images\" must be a non-empty list");
  }

  optics::StripeExtractor extractor(stripe_options);
  const std::string output = args.value("--output").value_or("-");
  const std::string target_kind = dataset.value("target_kind", "hole_grid");
  if (target_kind == "chessboard") return calibrate_with_chessboard(dataset, base, extractor, output);
  if (target_kind != "hole_grid") throw std::runtime_error("dataset: target_kind is \"hole_grid\" or \"chessboard\"");
  std::vector<calib::TargetView> targets;
  std::vector<calib::LaserView> lasers;
  optics::ImageSize image_size;
  for (const auto& entry : dataset.at("images")) {
    const std::string file = entry.at("file").get<std::string>();
    const std::string kind = entry.at("kind").get<std::string>();
    const double stage_mm = calib::number_from_json(entry, "stage_position_mm", file);
    const ImageFile image = read_image_file((base / file).string());
    if (image_size.width_px == 0) {
      image_size = {image.view.width_px, image.view.height_px};
    } else if (image.view.width_px != image_size.width_px || image.view.height_px != image_size.height_px) {
      throw std::runtime_error("image " + file + " differs in size from the first image");
    }
    if (kind == "target") {
      const auto detection = optics::detect_hole_grid(image.view, target_options);
      calib::TargetView view;
      view.stage_position_mm = stage_mm;
      view.source = file;
      for (const auto& hole : detection.holes) view.holes.push_back({hole.column, hole.row, hole.centroid_px});
      std::cerr << "calibrate-scanner: " << file << ": " << view.holes.size() << " holes (" << detection.rejected_border
                << " cut by the border, " << detection.unassigned << " without an id)\n";
      targets.push_back(view);
    } else if (kind == "laser") {
      calib::LaserView view;
      view.stage_position_mm = stage_mm;
      view.source = file;
      view.stripe_pixels = valid_stripe_pixels(extractor, image.view);
      std::cerr << "calibrate-scanner: " << file << ": " << view.stripe_pixels.size() << " stripe points\n";
      lasers.push_back(view);
    } else {
      throw std::runtime_error("image " + file + ": kind must be \"target\" or \"laser\", not \"" + kind + "\"");
    }
  }

  calib::ScannerCalibrationReport report;
  try {
    report = calib::calibrate_scanner(targets, lasers, image_size, options);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());
  }
  write_report(report, targets, lasers, options, output);
  return 0;
}

}  // namespace scancell::tool
