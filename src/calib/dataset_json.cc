#include "calib/dataset_json.h"

#include <cmath>
#include <fstream>
#include <iostream>
#include <stdexcept>

#include "base/bounded_json.h"
#include "geometry/abb_pose.h"

namespace scancell::calib {

double number_from_json(const nlohmann::json& value, const std::string& key, const std::string& where) {
  if (!value.is_object() || !value.contains(key)) throw std::runtime_error(where + ": missing '" + key + "'");
  const auto& number = value.at(key);
  if (!number.is_number() || !std::isfinite(number.get<double>())) {
    throw std::runtime_error(where + "." + key + ": expected a finite number");
  }
  return number.get<double>();
}

geometry::Isometry3 pose_from_json(const nlohmann::json& value, const std::string& where) {
  if (!value.is_object()) throw std::runtime_error(where + ": expected a pose {x, y, z, qw, qx, qy, qz}");
  geometry::AbbPose pose;
  pose.x_mm = number_from_json(value, "x", where);
  pose.y_mm = number_from_json(value, "y", where);
  pose.z_mm = number_from_json(value, "z", where);
  pose.q1 = number_from_json(value, "qw", where);
  pose.q2 = number_from_json(value, "qx", where);
  pose.q3 = number_from_json(value, "qy", where);
  pose.q4 = number_from_json(value, "qz", where);
  const std::string problem = geometry::check_abb_pose(pose);
  if (!problem.empty()) throw std::runtime_error(where + ": " + problem);
  return geometry::isometry_from_abb_pose(pose);
}

nlohmann::json pose_to_json(const geometry::Isometry3& pose) {
  const geometry::AbbPose abb = geometry::abb_pose_from_isometry(pose);
  return {{"x", abb.x_mm}, {"y", abb.y_mm}, {"z", abb.z_mm}, {"qw", abb.q1},
          {"qx", abb.q2},  {"qy", abb.q3},  {"qz", abb.q4}};
}

geometry::Vector3 point_from_json(const nlohmann::json& value, const std::string& where) {
  if (!value.is_array() || value.size() != 3) throw std::runtime_error(where + ": expected [x, y, z]");
  geometry::Vector3 point;
  for (int k = 0; k < 3; ++k) {
    if (!value[k].is_number() || !std::isfinite(value[k].get<double>())) {
      throw std::runtime_error(where + ": expected three finite numbers");
    }
    point(k) = value[k].get<double>();
  }
  return point;
}

std::vector<geometry::Vector3> points_from_json(const nlohmann::json& value, const std::string& where) {
  if (!value.is_array()) throw std::runtime_error(where + ": expected an array of [x, y, z]");
  std::vector<geometry::Vector3> points;
  points.reserve(value.size());
  for (std::size_t i = 0; i < value.size(); ++i) {
    points.push_back(point_from_json(value[i], where + "[" + std::to_string(i) + "]"));
  }
  return points;
}

nlohmann::json points_to_json(const std::vector<geometry::Vector3>& points) {
  nlohmann::json array = nlohmann::json::array();
  for (const auto& p : points) array.push_back({p.x(), p.y(), p.z()});
  return array;
}

nlohmann::json read_json_file(const std::string& path) {
  // Bounded before and while parsing (size first, then depth): a 50 MB file of '[' is refused at the 65th.
  try {
    return base::read_json_file(path, base::kDatasetJsonLimits);
  } catch (const base::JsonInputError& error) {
    throw std::runtime_error(error.what());  // names the file, the element and the byte
  }
}

nlohmann::json parse_json_text(const std::string& text, const std::string& what) {
  try {
    return base::parse_json(text, base::kDatasetJsonLimits, what);
  } catch (const base::JsonInputError& error) {
    throw std::runtime_error(error.what());
  }
}

void write_json_file(const std::string& path, const nlohmann::json& value) {
  if (path == "-") {
    std::cout << value.dump(2) << "\n";
    return;
  }
  std::ofstream out(path, std::ios::trunc);
  if (!out) throw std::runtime_error("cannot write " + path);
  out << value.dump(2) << "\n";
  if (!out) throw std::runtime_error("error writing " + path);
}

}  // namespace scancell::calib
