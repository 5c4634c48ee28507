#include "scan/point_cloud_io.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace scancell::scan {

namespace {

std::string lower_extension(const std::string& path) {
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos) return "";
  std::string extension = path.substr(dot + 1);
  std::transform(extension.begin(), extension.end(), extension.begin(), [](unsigned char c) { return std::tolower(c); });
  return extension;
}

std::size_t ply_type_size(const std::string& type) {
  if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
  if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
  if (type == "int" || type == "uint" || type == "float" || type == "int32" || type == "uint32" || type == "float32") return 4;
  if (type == "double" || type == "float64") return 8;
  return 0;
}

std::vector<Vector3> read_ply(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open " + path);
  std::string line;
  if (!std::getline(in, line) || line.rfind("ply", 0) != 0) throw std::runtime_error(path + ": not a PLY file");
  std::string format;
  std::size_t vertex_count = 0;
  bool in_vertex = false;
  struct Property {
    std::string name, type;
  };
  std::vector<Property> vertex_properties;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "format") {
      words >> format;
    } else if (keyword == "element") {
      std::string name;
      std::size_t count = 0;
      words >> name >> count;
      in_vertex = name == "vertex";
      if (in_vertex) vertex_count = count;
      else if (vertex_count == 0) throw std::runtime_error(path + ": elements before 'vertex' are not supported");
    } else if (keyword == "property" && in_vertex) {
      std::string type, name;
      words >> type;
      if (type == "list") throw std::runtime_error(path + ": list properties on vertices are not supported");
      words >> name;
      if (ply_type_size(type) == 0) throw std::runtime_error(path + ": unknown PLY type '" + type + "'");
      vertex_properties.push_back({name, type});
    } else if (keyword == "end_header") {
      break;
    }
  }
  int ix = -1, iy = -1, iz = -1;
  for (std::size_t k = 0; k < vertex_properties.size(); ++k) {
    if (vertex_properties[k].name == "x") ix = static_cast<int>(k);
    if (vertex_properties[k].name == "y") iy = static_cast<int>(k);
    if (vertex_properties[k].name == "z") iz = static_cast<int>(k);
  }
  if (ix < 0 || iy < 0 || iz < 0) throw std::runtime_error(path + ": the vertices have no x, y, z");
  std::vector<Vector3> points;
  points.reserve(vertex_count);
  if (format == "ascii") {
    for (std::size_t i = 0; i < vertex_count; ++i) {
      std::vector<double> values(vertex_properties.size());
      for (auto& value : values) {
        if (!(in >> value)) throw std::runtime_error(path + ": truncated at vertex " + std::to_string(i));
      }
      points.emplace_back(values[ix], values[iy], values[iz]);
    }
  } else if (format == "binary_little_endian") {
    std::size_t stride = 0;
    std::vector<std::size_t> offsets;
    for (const auto& property : vertex_properties) {
      offsets.push_back(stride);
      stride += ply_type_size(property.type);
    }
    std::vector<char> record(stride);
    auto value_at = [&](int k) {
      const auto& type = vertex_properties[static_cast<std::size_t>(k)].type;
      if (type == "double" || type == "float64") {
        double v;
        std::memcpy(&v, record.data() + offsets[static_cast<std::size_t>(k)], 8);
        return v;
      }
      if (type == "float" || type == "float32") {
        float v;
        std::memcpy(&v, record.data() + offsets[static_cast<std::size_t>(k)], 4);
        return static_cast<double>(v);
      }
      throw std::runtime_error(path + ": x, y, z must be float or double");
    };
    for (std::size_t i = 0; i < vertex_count; ++i) {
      if (!in.read(record.data(), static_cast<std::streamsize>(stride))) {
        throw std::runtime_error(path + ": truncated at vertex " + std::to_string(i));
      }
      points.emplace_back(value_at(ix), value_at(iy), value_at(iz));
    }
  } else {
    throw std::runtime_error(path + ": PLY format '" + format + "' is not supported (ascii, binary_little_endian)");
  }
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
      out << "ply\nformat binary_little_endian 1.0\ncomment scancell, millimetres\nelement vertex " << points_mm.size()
          << "\nproperty double x\nproperty double y\nproperty double z\nend_header\n";
      for (const auto& p : points_mm) out.write(reinterpret_cast<const char*>(p.data()), 3 * sizeof(double));
      break;
    }
    case CloudFormat::kXyz: {
      out.precision(10);
      for (const auto& p : points_mm) out << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
      break;
    }
    case CloudFormat::kPcd: {
      out << "# .PCD v0.7 - scancell, millimetres\nVERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH "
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
