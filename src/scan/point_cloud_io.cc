#include "scan/point_cloud_io.h"

#include "base/ply_file.h"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace scancell::scan {

namespace {

std::string lower_extension(const std::string& path) {
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos) return "";
  std::string extension = path.substr(dot + 1);
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return extension;
}

std::vector<Vector3> read_ply(const std::string& path) {
  const base::PlyMesh mesh = base::read_ply(path);
  std::vector<Vector3> points;
  points.reserve(mesh.vertices.size());
  for (const auto& v : mesh.vertices) points.emplace_back(v[0], v[1], v[2]);
  return points;
}

std::vector<Vector3> read_xyz(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::vector<Vector3> points;
  std::string line;
  std::size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::replace(line.begin(), line.end(), ',', ' ');
    std::istringstream words(line);
    double x, y, z;
    if (!(words >> x >> y >> z)) throw std::runtime_error(path + ":" + std::to_string(number) + ": expected 'x y z'");
    points.emplace_back(x, y, z);
  }
  return points;
}

}  // namespace

CloudFormat cloud_format_from_path(const std::string& path) {
  const std::string extension = lower_extension(path);
  if (extension == "ply") return CloudFormat::kPly;
  if (extension == "xyz" || extension == "txt") return CloudFormat::kXyz;
  if (extension == "pcd") return CloudFormat::kPcd;
  throw std::invalid_argument("unknown point-cloud extension in '" + path + "' (use .ply, .xyz or .pcd)");
}

void write_point_cloud(const std::string& path, const std::vector<Vector3>& points_mm) {
  write_point_cloud(path, points_mm, cloud_format_from_path(path));
}

void write_point_cloud(const std::string& path, const std::vector<Vector3>& points_mm, CloudFormat format) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error("cannot write " + path);
  switch (format) {
    case CloudFormat::kPly: {
      out.close();
      base::PlyMesh cloud;
      cloud.vertices.reserve(points_mm.size());
      for (const auto& p : points_mm) cloud.vertices.push_back({p.x(), p.y(), p.z()});
      base::write_ply(path, cloud, base::PlyEncoding::binary_float64, "scancell, millimetres");
      return;
    }
    case CloudFormat::kXyz: {
      out.precision(10);
      for (const auto& p : points_mm) out << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
      break;
    }
    case CloudFormat::kPcd: {
      out << "# .PCD v0.7 - scancell, millimetres\nVERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 "
             "1\nWIDTH "
          << points_mm.size() << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << points_mm.size() << "\nDATA ascii\n";
      out.precision(10);
      for (const auto& p : points_mm) out << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
      break;
    }
  }
  if (!out) throw std::runtime_error("error writing " + path);
}

std::vector<Vector3> read_point_cloud(const std::string& path) {
  CloudFormat format;
  try {
    format = cloud_format_from_path(path);
  } catch (const std::invalid_argument& error) {
    throw std::runtime_error(error.what());
  }
  if (format == CloudFormat::kPly) return read_ply(path);
  if (format == CloudFormat::kXyz) return read_xyz(path);
  throw std::runtime_error(path + ": reading PCD is not supported (PLY or XYZ)");
}

}  // namespace scancell::scan
