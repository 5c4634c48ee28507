#include "scan/scan_recording.h"

#include <algorithm>
#include <fstream>
#include <stdexcept>

#include "calib/dataset_json.h"
#include "optics/laser_plane.h"

namespace scancell::scan {

namespace {

RecordedProfile profile_from(const nlohmann::json& profile, const std::string& where) {
  if (!profile.is_object()) throw std::runtime_error(where + ": expected an object");
  RecordedProfile parsed;
  parsed.mid_exposure_time_s = calib::number_from_json(profile, "time_s", where);
  parsed.table_angle_rad =
      profile.contains("table_angle_deg")
          ? geometry::radians_from_degrees(calib::number_from_json(profile, "table_angle_deg", where))
          : 0.0;
  // "flange_pose" in the tool's format, "base_from_flange" in the daemon's.
  for (const char* key : {"flange_pose", "base_from_flange"}) {
    if (profile.contains(key)) parsed.base_from_flange = calib::pose_from_json(profile.at(key), where + "." + key);
  }
  if (profile.contains("points")) {
    parsed.points_scanner_mm = calib::points_from_json(profile.at("points"), where + ".points");
  } else if (profile.contains("stripe")) {
    const auto& stripe = profile.at("stripe");
    if (!stripe.is_array()) throw std::runtime_error(where + ".stripe: expected an array of [u, v]");
    for (std::size_t k = 0; k < stripe.size(); ++k) {
      const auto& uv = stripe[k];
      if (!uv.is_array() || uv.size() != 2 || !uv[0].is_number() || !uv[1].is_number()) {
        throw std::runtime_error(where + ".stripe[" + std::to_string(k) + "]: expected [u, v]");
      }
      parsed.stripe_pixels.emplace_back(uv[0].get<double>(), uv[1].get<double>());
    }
  } else {
    throw std::runtime_error(where + ": needs 'points' (scanner frame) or 'stripe' (pixels)");
  }
  return parsed;
}

// The daemon's JSON-lines recording: a header, then one {"profile": …} or {"pose": …} per line.
ScanRecording recording_from_lines(std::istream& in, const std::string& path) {
  ScanRecording recording;
  std::string line;
  std::size_t number = 0;
  int version = kScanRecordingVersion;
  while (std::getline(in, line)) {
    ++number;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const std::string where = path + ":" + std::to_string(number);
    nlohmann::json value;
    try {
      value = nlohmann::json::parse(line);
    } catch (const nlohmann::json::parse_error& error) {
      // A last line without its newline was cut short by an unclean stop (SIGKILL, power): what came before
      // it is the recording.
      if (in.eof()) {
        recording.cut_short = true;
        break;
      }
      throw std::runtime_error(where + ": not valid JSON (" + error.what() + ")");
    }
    if (value.contains("format")) {
      if (value.at("format") != kScanRecordingFormat)
        throw std::runtime_error(where + ": not a scancell scan recording");
      const auto& given = value.value("version", nlohmann::json(1));
      if (!given.is_number_integer() || given.get<int>() < 1 || given.get<int>() > kScanRecordingVersion) {
        throw std::runtime_error(where + ": recording version " + given.dump() + " is not one this build reads (1 to " +
                                 std::to_string(kScanRecordingVersion) + ")");
      }
      version = given.get<int>();
    } else if (value.contains("profile")) {
      recording.profiles.push_back(profile_from(value.at("profile"), where + ": profile"));
    } else if (value.contains("pose")) {
      recording.pose_stream.push_back({calib::number_from_json(value.at("pose"), "time_s", where + ": pose"),
                                       calib::pose_from_json(value.at("pose"), where + ": pose")});
    }
  }
  // Version 1 stored the pose looked up from the stream on continuous profiles too; the stream decides.
  if (version == 1 && !recording.pose_stream.empty()) {
    for (auto& profile : recording.profiles) profile.base_from_flange.reset();
  }
  // The daemon writes each pass's pose samples after its profiles: sort, and refuse repeated times.
  std::sort(recording.pose_stream.begin(), recording.pose_stream.end(),
            [](const auto& a, const auto& b) { return a.time_s < b.time_s; });
  // Version-1 files hold each pass's samples from a second before it began, so consecutive passes repeat
  // samples: an identical repeat is one sample; two different poses at one time are an error.
  std::vector<geometry::TimedPose> unique;
  unique.reserve(recording.pose_stream.size());
  for (const auto& sample : recording.pose_stream) {
    if (!unique.empty() && sample.time_s == unique.back().time_s) {
      if (!sample.base_from_flange.isApprox(unique.back().base_from_flange, 1e-12)) {
        throw std::runtime_error(path + ": two different pose samples at the same time (" +
                                 std::to_string(sample.time_s) + " s)");
      }
      continue;
    }
    unique.push_back(sample);
  }
  recording.pose_stream = std::move(unique);
  return recording;
}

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
    recording.profiles.push_back(profile_from(profile, where));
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

ScanRecordingWriter::ScanRecordingWriter(const std::filesystem::path& path, const nlohmann::json& header)
    : path_(path), file_(path) {
  nlohmann::json first = header.is_object() ? header : nlohmann::json::object();
  first["format"] = kScanRecordingFormat;
  first["version"] = kScanRecordingVersion;
  file_ << first.dump() << '\n';
  check();
}

void ScanRecordingWriter::add_profile(double mid_exposure_time_s, double table_angle_rad,
                                      const std::vector<Eigen::Vector2f>& stripe_pixels,
                                      const std::optional<Isometry3>& measured_base_from_flange) {
  nlohmann::json stripe = nlohmann::json::array();
  for (const auto& pixel : stripe_pixels) stripe.push_back({pixel.x(), pixel.y()});
  nlohmann::json line = {{"time_s", mid_exposure_time_s},
                         {"table_angle_deg", geometry::degrees_from_radians(table_angle_rad)},
                         {"stripe", std::move(stripe)}};
  if (measured_base_from_flange) line["base_from_flange"] = calib::pose_to_json(*measured_base_from_flange);
  file_ << nlohmann::json{{"profile", std::move(line)}}.dump() << '\n';
}

void ScanRecordingWriter::add_pose(const geometry::TimedPose& sample) {
  // Each pass hands over its samples from a little before it began: keep the stream strictly increasing.
  if (last_pose_time_s_ && !(sample.time_s > *last_pose_time_s_)) return;
  last_pose_time_s_ = sample.time_s;
  nlohmann::json pose = calib::pose_to_json(sample.base_from_flange);
  pose["time_s"] = sample.time_s;
  file_ << nlohmann::json{{"pose", std::move(pose)}}.dump() << '\n';
}

void ScanRecordingWriter::flush() {
  file_.flush();
  check();
}

void ScanRecordingWriter::close() {
  if (!file_.is_open()) return;
  file_.flush();
  check();
  file_.close();
}

void ScanRecordingWriter::check() const {
  if (!file_) throw std::runtime_error("cannot write the scan recording " + path_.string());
}

ScanRecording parse_scan_recording(const std::string& json_text) {
  try {
    return recording_from(nlohmann::json::parse(json_text));
  } catch (const nlohmann::json::parse_error& error) {
    throw std::runtime_error(std::string("recording: not valid JSON (") + error.what() + ")");
  }
}

ScanRecording read_scan_recording(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::string first_line;
  std::getline(in, first_line);
  // One JSON object per line (the daemon's recording) or one JSON document.
  bool lines = false;
  try {
    const auto first = nlohmann::json::parse(first_line);
    lines = first.is_object() && (first.contains("format") || first.contains("profile") || first.contains("pose"));
  } catch (const nlohmann::json::parse_error&) {
    lines = false;
  }
  in.clear();
  in.seekg(0);
  if (lines) return recording_from_lines(in, path);
  return recording_from(calib::read_json_file(path));
}

bool recording_needs_triangulation(const ScanRecording& recording) {
  return std::any_of(recording.profiles.begin(), recording.profiles.end(),
                     [](const RecordedProfile& profile) { return !profile.stripe_pixels.empty(); });
}

std::size_t triangulate_recording(const calib::ScannerCalibration& scanner, ScanRecording* recording) {
  std::size_t dropped = 0;
  for (auto& profile : recording->profiles) {
    for (const auto& pixel : profile.stripe_pixels) {
      if (const auto point = optics::triangulate(*scanner.camera, scanner.laser_plane, pixel)) {
        profile.points_scanner_mm.push_back(*point);
      } else {
        ++dropped;
      }
    }
  }
  return dropped;
}

std::string scan_recording_to_json(const ScanRecording& recording) {
  nlohmann::json root;
  root["profiles"] = nlohmann::json::array();
  for (const auto& profile : recording.profiles) {
    nlohmann::json entry = {{"time_s", profile.mid_exposure_time_s},
                            {"table_angle_deg", geometry::degrees_from_radians(profile.table_angle_rad)}};
    if (!profile.stripe_pixels.empty() && profile.points_scanner_mm.empty()) {
      entry["stripe"] = nlohmann::json::array();
      for (const auto& uv : profile.stripe_pixels) entry["stripe"].push_back({uv.x(), uv.y()});
    } else {
      entry["points"] = calib::points_to_json(profile.points_scanner_mm);
    }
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
      files.calibration.flange_from_scanner =
          calib::pose_from_json(root.at("flange_from_scanner"), path + ": flange_from_scanner");
      has_flange_from_scanner = true;
    }
    if (root.contains("base_from_table")) {
      files.calibration.base_from_table = calib::pose_from_json(root.at("base_from_table"), path + ": base_from_table");
      files.has_base_from_table = true;
    }
    if (root.contains("camera_to_robot_time_offset_s")) {
      files.calibration.camera_to_robot_time_offset_s =
          calib::number_from_json(root, "camera_to_robot_time_offset_s", path);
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
    throw std::runtime_error(
        "the recording turns the table (or asks for the table frame) but no calibration file "
        "holds base_from_table");
  }
  try {
    return reconstruct(recording.profiles, recording.pose_stream, calibration.calibration, options);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());
  }
}

}  // namespace scancell::scan
