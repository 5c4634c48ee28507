#include "calib/scanner_calibration_file.h"

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

#include "geometry/rigid_transform.h"

namespace scancell::calib {
namespace {

using nlohmann::json;

json vector_json(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

json statistics_json(const ReprojectionStatistics& stats) {
  return {{"points", stats.points}, {"rms_px", stats.rms_px}, {"max_px", stats.max_px}};
}

json laser_json(const LaserPlaneStatistics& laser) {
  return {{"plane",
           {{"a", laser.plane.normal.x()},
            {"b", laser.plane.normal.y()},
            {"c", laser.plane.normal.z()},
            {"d", laser.plane.offset_mm}}},
          {"points", laser.points},
          {"inliers", laser.inliers},
          {"d_n_mm", laser.d_n_mm},
          {"d_z_mm", laser.d_z_mm}};
}

json camera_json(const optics::CameraModel& camera) {
  const auto& k = camera.intrinsics();
  json out = {{"model", camera.kind()},
              {"image_size", json::array({camera.image_size().width_px, camera.image_size().height_px})},
              {"fx_px", k.fx_px},
              {"fy_px", k.fy_px},
              {"cx_px", k.cx_px},
              {"cy_px", k.cy_px},
              {"skew", k.skew}};
  if (const auto* dlt = dynamic_cast<const optics::DltCameraModel*>(&camera)) {
    const auto& d = dlt->distortion();
    out["distortion"] = {{"k1", d.k1}, {"k2", d.k2}, {"k3", d.k3}, {"p1", d.p1}, {"p2", d.p2}, {"units", "pixel"}};
    const optics::DltMatrix matrix = dlt->dlt_matrix();
    json rows = json::array();
    for (int r = 0; r < 3; ++r) rows.push_back({matrix(r, 0), matrix(r, 1), matrix(r, 2), matrix(r, 3)});
    out["dlt_matrix"] = rows;
  } else if (const auto* opencv = dynamic_cast<const optics::OpenCvCameraModel*>(&camera)) {
    const auto& d = opencv->distortion();
    out["distortion"] = {{"k1", d.k1}, {"k2", d.k2}, {"k3", d.k3}, {"p1", d.p1}, {"p2", d.p2}, {"units", "normalised"}};
  }
  const Eigen::Matrix3d rotation = camera.camera_from_scanner().linear();
  json rotation_rows = json::array();
  for (int r = 0; r < 3; ++r) rotation_rows.push_back({rotation(r, 0), rotation(r, 1), rotation(r, 2)});
  out["camera_from_scanner"] = {{"rotation", rotation_rows},
                                {"translation_mm", vector_json(camera.camera_from_scanner().translation())}};
  return out;
}

const json& required(const json& object, const char* key) {
  if (!object.is_object() || !object.contains(key)) {
    throw std::invalid_argument(std::string("scanner calibration file: missing \"") + key + "\"");
  }
  return object.at(key);
}

double number(const json& object, const char* key) {
  const json& value = required(object, key);
  if (!value.is_number())
    throw std::invalid_argument(std::string("scanner calibration file: \"") + key + "\" is not a number");
  return value.get<double>();
}

}  // namespace

std::string scanner_calibration_to_json(const ScannerCalibrationReport& report, const std::vector<TargetView>& targets,
                                        const std::vector<LaserView>& lasers,
                                        const ScannerCalibrationOptions& options) {
  if (!report.camera) throw std::invalid_argument("scanner calibration report has no camera");
  json per_view = json::array();
  for (size_t i = 0; i < report.reprojection_per_view.size() && i < targets.size(); ++i) {
    json view = statistics_json(report.reprojection_per_view[i]);
    view["source"] = targets[i].source;
    view["stage_position_mm"] = targets[i].stage_position_mm;
    per_view.push_back(view);
  }
  json target_data = json::array();
  for (const auto& view : targets) {
    json holes = json::array();
    for (const auto& hole : view.holes) holes.push_back({hole.column, hole.row, hole.pixel.x(), hole.pixel.y()});
    target_data.push_back(
        {{"source", view.source}, {"stage_position_mm", view.stage_position_mm}, {"holes_column_row_u_v", holes}});
  }
  json laser_data = json::array();
  for (const auto& view : lasers) {
    json points = json::array();
    for (const auto& pixel : view.stripe_pixels) points.push_back({pixel.x(), pixel.y()});
    laser_data.push_back(
        {{"source", view.source}, {"stage_position_mm", view.stage_position_mm}, {"stripe_u_v", points}});
  }
  json out = {{"format", "scancell.scanner_calibration"},
              {"version", 1},
              {"camera", camera_json(*report.camera)},
              {"laser_plane", laser_json(report.laser)["plane"]},
              {"stage_direction", vector_json(report.stage_direction)},
              {"target_flipped", report.target_flipped},
              {"residuals",
               {{"reprojection", statistics_json(report.reprojection)},
                {"per_view", per_view},
                {"laser", laser_json(report.laser)}}},
              {"solver",
               {{"iterations", report.iterations},
                {"converged", report.converged},
                {"initial_cost", report.initial_cost},
                {"final_cost", report.final_cost},
                {"message", report.solver_message}}},
              {"options",
               {{"model", to_string(options.model)},
                {"hole_pitch_mm", options.hole_pitch_mm},
                {"refine_stage_direction", options.refine_stage_direction},
                {"stage_direction_prior_rad", options.stage_direction_prior_rad},
                {"refine_k3", options.refine_k3},
                {"refine_tangential", options.refine_tangential},
                {"huber_px", options.huber_px},
                {"flip_left_handed_target", options.flip_left_handed_target}}},
              {"data", {{"targets", target_data}, {"lasers", laser_data}}}};
  if (report.uncertainty_estimated) {  // left out when not computed (the chessboard path)
    out["uncertainty_1sigma"] = {
        {"fx_px", report.intrinsics_sigma_px(0)},
        {"fy_px", report.intrinsics_sigma_px(1)},
        {"cx_px", report.intrinsics_sigma_px(2)},
        {"cy_px", report.intrinsics_sigma_px(3)},
        {"stage_tilt_rad", report.stage_tilt_sigma_rad},
        {"distortion", std::vector<double>(report.distortion_sigma.data(), report.distortion_sigma.data() + 5)},
        {"laser_plane_tilt_rad", report.laser_plane_tilt_sigma_rad},
        {"laser_plane_offset_mm", report.laser_plane_offset_sigma_mm}};
    json points = json::array();
    for (const auto& point : report.point_sigma) {
      points.push_back({{"where", point.where},
                        {"pixel", {point.pixel.x(), point.pixel.y()}},
                        {"point_mm", {point.point_mm.x(), point.point_mm.y(), point.point_mm.z()}},
                        {"sigma_mm", point.sigma_mm}});
    }
    out["uncertainty_1sigma"]["scanned_point"] = points;
  } else if (!report.uncertainty_note.empty()) {
    out["uncertainty_1sigma"] = {{"not_estimated", report.uncertainty_note}};
  }
  if (report.dlt_camera) {  // absent for the chessboard path (left out rather than null)
    out["dlt_only"] = {{"camera", camera_json(*report.dlt_camera)},
                       {"reprojection", statistics_json(report.dlt_reprojection)},
                       {"laser", laser_json(report.dlt_laser)}};
  }
  return out.dump(2);
}

void write_scanner_calibration(const std::string& path, const ScannerCalibrationReport& report,
                               const std::vector<TargetView>& targets, const std::vector<LaserView>& lasers,
                               const ScannerCalibrationOptions& options) {
  const std::string text = scanner_calibration_to_json(report, targets, lasers, options);
  const std::string temporary = path + ".tmp";
  {
    std::ofstream out(temporary, std::ios::trunc);
    out << text << "\n";
    if (!out.flush()) throw std::runtime_error("cannot write " + temporary);
  }
  if (std::rename(temporary.c_str(), path.c_str()) != 0) {
    std::remove(temporary.c_str());
    throw std::runtime_error("cannot rename " + temporary + " to " + path);
  }
}

ScannerCalibration scanner_calibration_from_json(const std::string& text) {
  json root;
  try {
    root = json::parse(text);
  } catch (const json::parse_error& error) {
    throw std::invalid_argument(std::string("scanner calibration file: not JSON: ") + error.what());
  }
  if (!root.is_object() || root.value("format", "") != "scancell.scanner_calibration") {
    throw std::invalid_argument("scanner calibration file: \"format\" is not \"scancell.scanner_calibration\"");
  }
  const json& camera = required(root, "camera");
  optics::PinholeIntrinsics intrinsics;
  intrinsics.fx_px = number(camera, "fx_px");
  intrinsics.fy_px = number(camera, "fy_px");
  intrinsics.cx_px = number(camera, "cx_px");
  intrinsics.cy_px = number(camera, "cy_px");
  intrinsics.skew = camera.contains("skew") ? number(camera, "skew") : 0.0;
  const json& size = required(camera, "image_size");
  if (!size.is_array() || size.size() != 2)
    throw std::invalid_argument("scanner calibration file: image_size is not [w, h]");
  const optics::ImageSize image_size{size[0].get<int>(), size[1].get<int>()};
  const json& pose = required(camera, "camera_from_scanner");
  const json& rotation_rows = required(pose, "rotation");
  const json& translation = required(pose, "translation_mm");
  if (!rotation_rows.is_array() || rotation_rows.size() != 3 || !translation.is_array() || translation.size() != 3) {
    throw std::invalid_argument(
        "scanner calibration file: camera_from_scanner needs a 3x3 rotation and 3 translation values");
  }
  Eigen::Matrix3d rotation;
  for (int r = 0; r < 3; ++r) {
    if (!rotation_rows[r].is_array() || rotation_rows[r].size() != 3) {
      throw std::invalid_argument("scanner calibration file: rotation is not 3x3");
    }
    for (int c = 0; c < 3; ++c) rotation(r, c) = rotation_rows[r][c].get<double>();
  }
  const Eigen::Isometry3d camera_from_scanner = geometry::make_isometry(
      rotation,
      Eigen::Vector3d(translation[0].get<double>(), translation[1].get<double>(), translation[2].get<double>()));
  const json& distortion = required(camera, "distortion");
  const std::string model = required(camera, "model").get<std::string>();
  ScannerCalibration result;
  if (model == "dlt") {
    optics::DltDistortion d{number(distortion, "k1"), number(distortion, "k2"), number(distortion, "k3"),
                            number(distortion, "p1"), number(distortion, "p2")};
    result.camera = std::make_unique<optics::DltCameraModel>(intrinsics, d, camera_from_scanner, image_size);
  } else if (model == "opencv") {
    optics::OpenCvDistortion d{number(distortion, "k1"), number(distortion, "k2"), number(distortion, "p1"),
                               number(distortion, "p2"), number(distortion, "k3")};
    result.camera = std::make_unique<optics::OpenCvCameraModel>(intrinsics, d, camera_from_scanner, image_size);
  } else {
    throw std::invalid_argument("scanner calibration file: unknown camera model \"" + model + "\"");
  }
  const json& plane = required(root, "laser_plane");
  result.laser_plane = optics::LaserPlane::from_coefficients(number(plane, "a"), number(plane, "b"), number(plane, "c"),
                                                             number(plane, "d"));
  if (root.contains("stage_direction")) {
    const json& d = root.at("stage_direction");
    result.stage_direction = Eigen::Vector3d(d.at(0).get<double>(), d.at(1).get<double>(), d.at(2).get<double>());
  }
  return result;
}

ScannerCalibration read_scanner_calibration(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read scanner calibration " + path);
  std::stringstream text;
  text << in.rdbuf();
  return scanner_calibration_from_json(text.str());
}

}  // namespace scancell::calib
