#include "scan/scan_recording.h"

#include <algorithm>
#include <stdexcept>

#include "calib/dataset_json.h"

namespace scancell::scan {

namespace {

ScanRecording recording_from(const nlohmann::json& root) {
  if (!root.is_object() || !root.contains("profiles") || !root.at("profiles").is_array()) {
    throw std::runtime_error("recording: expected {profiles: [...], pose_stream: [...]}");
  }
  ScanRecording recording;
  const auto& profiles = root.at("profiles");
  for (std::size_t i = 0; i < profiles.size(); ++i) {
    const std::string where = "profiles[" + std::to_string(i) + "]";
    const auto& profile = profiles[i];
    if (!profile.is_object()) throw std::runtime_error(where + ": expected an object");
    if (profile.contains("image_points") && !profile.contains("points")) {
      throw std::runtime_error(where + ": image points need the scanner calibration's triangulation, which "
                                       "reconstruct cannot read from a file yet; record scanner-frame 'points'");
    }
    RecordedProfile parsed;
    parsed.mid_exposure_time_s = calib::number_from_json(profile, "time_s", where);
    parsed.table_angle_rad =
        profile.contains("table_angle_deg")
            ? geometry::radians_from_degrees(calib::number_from_json(profile, "table_angle_deg", where))
            : 0.0;
    if (profile.contains("flange_pose")) {
      parsed.base_from_flange = calib::pose_from_json(profile.at("flange_pose"), where + ".flange_pose");
    }
    if (!profile.contains("points")) throw std::runtime_error(where + ": missing 'points'");
    parsed.points_scanner_mm = calib::points_from_json(profile.at("points"), where + ".points");
    recording.profiles.push_back(std::move(parsed));
  }
  if (root.contains("pose_stream")) {
    const auto& stream = root.at("pose_stream");
    if (!stream.is_array()) throw std::runtime_error("pose_stream: expected an array");
    for (std::size_t i = 0; i < stream.size(); ++i) {
      const std::string where = "pose_stream[" + std::to_string(i) + "]";
      recording.pose_stream.push_back(
          {calib::number_from_json(stream[i], "time_s", where), calib::pose_from_json(stream[i], where)});
      if (i > 0 && !(recording.pose_stream[i].time_s > recording.pose_stream[i - 1].time_s)) {
        throw std::runtime_error(where + ".time_s: the pose stream must be strictly increasing in time");
      }
    }
  }
  return recording;
}

}  // namespace

ScanRecording parse_scan_recording(const std::string& json_text) {
  try {
    return recording_from(nlohmann::json::parse(json_text));
  } catch (const nlohmann::json::parse_error& error) {
    throw std::runtime_error(std::string("recording: not valid JSON (") + error.what() + ")");
  }
}

ScanRecording read_scan_recording(const std::string& path) { return recording_from(calib::read_json_file(path)); }

std::string scan_recording_to_json(const ScanRecording& recording) {
  nlohmann::json root;
  root["profiles"] = nlohmann::json::array();
  for (const auto& profile : recording.profiles) {
    nlohmann::json entry = {{"time_s", profile.mid_exposure_time_s},
                            {"table_angle_deg", geometry::degrees_from_radians(profile.table_angle_rad)},
                            {"points", calib::points_to_json(profile.points_scanner_mm)}};
    if (profile.base_from_flange) entry["flange_pose"] = calib::pose_to_json(*profile.base_from_flange);
    root["profiles"].push_back(std::move(entry));
  }
  root["pose_stream"] = nlohmann::json::array();
  for (const auto& sample : recording.pose_stream) {
    nlohmann::json entry = calib::pose_to_json(sample.base_from_flange);
    entry["time_s"] = sample.time_s;
    root["pose_stream"].push_back(std::move(entry));
  }
  return root.dump();
}

CellCalibrationFiles read_cell_calibration(const std::vector<std::string>& paths) {
  CellCalibrationFiles files;
  bool has_flange_from_scanner = false;
  for (const auto& path : paths) {
    const nlohmann::json root = calib::read_json_file(path);
    if (!root.is_object()) throw std::runtime_error(path + ": expected a JSON object");
    if (root.contains("flange_from_scanner")) {
      files.calibration.flange_from_scanner = calib::pose_from_json(root.at("flange_from_scanner"), path + ": flange_from_scanner");
      has_flange_from_scanner = true;
    }
    if (root.contains("base_from_table")) {
      files.calibration.base_from_table = calib::pose_from_json(root.at("base_from_table"), path + ": base_from_table");
      files.has_base_from_table = true;
    }
    if (root.contains("camera_to_robot_time_offset_s")) {
      files.calibration.camera_to_robot_time_offset_s = calib::number_from_json(root, "camera_to_robot_time_offset_s", path);
    }
  }
  if (!has_flange_from_scanner) throw std::runtime_error("no calibration file holds flange_from_scanner");
  return files;
}

ReconstructionReport reconstruct_recording(const ScanRecording& recording, const CellCalibrationFiles& calibration,
                                           const ReconstructionOptions& options) {
  const bool turned = std::any_of(recording.profiles.begin(), recording.profiles.end(),
                                  [](const RecordedProfile& profile) { return profile.table_angle_rad != 0.0; });
  if ((turned || options.frame == OutputFrame::kTable) && !calibration.has_base_from_table) {
    throw std::runtime_error("the recording turns the table (or asks for the table frame) but no calibration file "
                             "holds base_from_table");
  }
  try {
    return reconstruct(recording.profiles, recording.pose_stream, calibration.calibration, options);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());
  }
}

}  // namespace scancell::scan
