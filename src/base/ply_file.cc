#include "base/ply_file.h"

#include <bit>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace scancell::base {
namespace {

enum class Scalar { int8, uint8, int16, uint16, int32, uint32, float32, float64 };

bool scalar_from_name(const std::string& name, Scalar& out) {
  static const std::pair<const char*, Scalar> kNames[] = {
      {"char", Scalar::int8},      {"int8", Scalar::int8},       {"uchar", Scalar::uint8},
      {"uint8", Scalar::uint8},    {"short", Scalar::int16},     {"int16", Scalar::int16},
      {"ushort", Scalar::uint16},  {"uint16", Scalar::uint16},   {"int", Scalar::int32},
      {"int32", Scalar::int32},    {"uint", Scalar::uint32},     {"uint32", Scalar::uint32},
      {"float", Scalar::float32},  {"float32", Scalar::float32}, {"double", Scalar::float64},
      {"float64", Scalar::float64}};
  for (const auto& [text, scalar] : kNames) {
    if (name == text) {
      out = scalar;
      return true;
    }
  }
  return false;
}

std::size_t scalar_size(Scalar scalar) {
  switch (scalar) {
    case Scalar::int8:
    case Scalar::uint8:
      return 1;
    case Scalar::int16:
    case Scalar::uint16:
      return 2;
    case Scalar::int32:
    case Scalar::uint32:
    case Scalar::float32:
      return 4;
    case Scalar::float64:
      return 8;
  }
  return 0;
}

struct Property {
  std::string name;
  Scalar type = Scalar::float32;
  bool is_list = false;
  Scalar count_type = Scalar::uint8;
};

struct Element {
  std::string name;
  std::uint64_t count = 0;
  std::vector<Property> properties;
};

enum class Format { ascii, little_endian, big_endian };

// A header line longer than this is not a PLY header (the longest real ones are comments of a few hundred).
constexpr std::size_t kMaxHeaderLineBytes = 4096;

class Reader {
 public:
  // `in` holds `bytes` bytes from its start; `name` prefixes every error.
  Reader(std::istream& in, std::uint64_t bytes, std::string name)
      : in_(in), path_(std::move(name)), file_bytes_(bytes) {}

  PlyMesh read() {
    read_header();
    PlyMesh mesh;
    for (const Element& element : elements_) {
      // The smallest a record can be: a binary one's fixed part, an ascii one's "v " per property.
      std::uint64_t min_record = 0;
      for (const Property& property : element.properties) {
        min_record +=
            format_ == Format::ascii ? 2 : scalar_size(property.is_list ? property.count_type : property.type);
      }
      const std::uint64_t remaining = file_bytes_ - static_cast<std::uint64_t>(in_.tellg());
      // An element of no properties costs a loop per record and holds nothing: its count bounds nothing.
      if (element.properties.empty() && element.count > 0)
        fail("the element '" + element.name + "' has " + std::to_string(element.count) + " records of no property");
      if (min_record > 0 && element.count > remaining / min_record) {
        fail("the header claims " + std::to_string(element.count) + " " + element.name + " records; the " +
             std::to_string(remaining) + " bytes after it cannot hold them");
      }
      if (element.name == "vertex")
        read_vertices(element, mesh);
      else if (element.name == "face")
        read_faces(element, mesh);
      else
        skip(element);
    }
    for (const auto& triangle : mesh.triangles) {
      for (const std::uint32_t index : triangle) {
        if (index >= mesh.vertices.size())
          fail("a face refers to vertex " + std::to_string(index) + " of " + std::to_string(mesh.vertices.size()));
      }
    }
    return mesh;
  }

 private:
  [[noreturn]] void fail(const std::string& what) const { throw std::runtime_error(path_ + ": " + what); }

  void read_header() {
    std::string line;
    if (!header_line(line) || (line != "ply" && line != "ply\r")) fail("not a PLY file (no 'ply' line)");
    bool have_format = false;
    for (int lines = 0;; ++lines) {
      if (lines > 10000 || !header_line(line)) fail("the header has no end_header");
      if (!line.empty() && line.back() == '\r') line.pop_back();
      std::istringstream words(line);
      std::string keyword;
      words >> keyword;
      if (keyword == "format") {
        std::string name;
        words >> name;
        if (name == "ascii")
          format_ = Format::ascii;
        else if (name == "binary_little_endian")
          format_ = Format::little_endian;
        else if (name == "binary_big_endian")
          format_ = Format::big_endian;
        else
          fail("unknown format '" + name + "'");
        have_format = true;
      } else if (keyword == "element") {
        Element element;
        if (!(words >> element.name >> element.count)) fail("bad element line '" + line + "'");
        elements_.push_back(element);
      } else if (keyword == "property") {
        if (elements_.empty()) fail("a property before any element");
        Property property;
        std::string type;
        words >> type;
        if (type == "list") {
          std::string count_type;
          words >> count_type >> type;
          property.is_list = true;
          if (!scalar_from_name(count_type, property.count_type)) fail("unknown PLY type '" + count_type + "'");
        }
        if (!scalar_from_name(type, property.type)) fail("unknown PLY type '" + type + "'");
        if (!(words >> property.name)) fail("bad property line '" + line + "'");
        elements_.back().properties.push_back(property);
      } else if (keyword == "end_header") {
        break;
      } else if (keyword != "comment" && keyword != "obj_info" && !keyword.empty()) {
        fail("unknown header line '" + line.substr(0, 60) + "'");
      }
    }
    if (!have_format) fail("the header has no format line");
  }

  // One header line, at most kMaxHeaderLineBytes long (else refused: a file of one endless line is not read
  // into memory whole).
  bool header_line(std::string& line) {
    line.clear();
    for (char c; in_.get(c);) {
      if (c == '\n') return true;
      if (line.size() >= kMaxHeaderLineBytes)
        fail("a header line longer than " + std::to_string(kMaxHeaderLineBytes) + " bytes");
      line.push_back(c);
    }
    return !line.empty();
  }

  double value(Scalar type, const char* what) {
    if (format_ == Format::ascii) {
      double v = 0;
      if (!(in_ >> v)) fail(std::string("truncated or not a number in the ") + what);
      return v;
    }
    unsigned char raw[8];
    const std::size_t size = scalar_size(type);
    if (!in_.read(reinterpret_cast<char*>(raw), static_cast<std::streamsize>(size))) {
      fail(std::string("truncated in the ") + what);
    }
    if ((format_ == Format::big_endian) != (std::endian::native == std::endian::big)) {
      for (std::size_t i = 0; i < size / 2; ++i) std::swap(raw[i], raw[size - 1 - i]);
    }
    switch (type) {
      case Scalar::int8:
        return static_cast<signed char>(raw[0]);
      case Scalar::uint8:
        return raw[0];
      case Scalar::int16:
        return load<std::int16_t>(raw);
      case Scalar::uint16:
        return load<std::uint16_t>(raw);
      case Scalar::int32:
        return load<std::int32_t>(raw);
      case Scalar::uint32:
        return load<std::uint32_t>(raw);
      case Scalar::float32:
        return load<float>(raw);
      case Scalar::float64:
        return load<double>(raw);
    }
    return 0;
  }

  template <typename T>
  static double load(const unsigned char* raw) {
    T v;
    std::memcpy(&v, raw, sizeof v);
    return static_cast<double>(v);
  }

  // A list's length, bounded so a hostile count cannot make one record huge.
  std::size_t list_length(const Property& property, const char* what) {
    const double count = value(property.count_type, what);
    if (!(count >= 0 && count <= 1000)) fail(std::string("a list of ") + std::to_string(count) + " in the " + what);
    return static_cast<std::size_t>(count);
  }

  void read_vertices(const Element& element, PlyMesh& mesh) {
    int axis_of[3] = {-1, -1, -1};
    for (std::size_t k = 0; k < element.properties.size(); ++k) {
      const Property& property = element.properties[k];
      for (int axis = 0; axis < 3; ++axis) {
        if (!property.is_list && property.name == std::string(1, "xyz"[axis])) axis_of[axis] = static_cast<int>(k);
      }
    }
    if (axis_of[0] < 0 || axis_of[1] < 0 || axis_of[2] < 0) fail("the vertices have no x, y, z");
    mesh.vertices.reserve(element.count);
    std::vector<double> values(element.properties.size());
    for (std::uint64_t i = 0; i < element.count; ++i) {
      for (std::size_t k = 0; k < element.properties.size(); ++k) {
        const Property& property = element.properties[k];
        if (property.is_list) {
          const std::size_t n = list_length(property, "vertices");
          for (std::size_t j = 0; j < n; ++j) value(property.type, "vertices");
        } else {
          values[k] = value(property.type, "vertices");
        }
      }
      const std::array<double, 3> vertex{values[axis_of[0]], values[axis_of[1]], values[axis_of[2]]};
      // A NaN or infinite coordinate would poison every fit and merge downstream: refused here, named.
      if (!std::isfinite(vertex[0]) || !std::isfinite(vertex[1]) || !std::isfinite(vertex[2]))
        fail("vertex " + std::to_string(i) + " is not finite");
      mesh.vertices.push_back(vertex);
    }
  }

  void read_faces(const Element& element, PlyMesh& mesh) {
    std::vector<std::uint32_t> indices;
    for (std::uint64_t i = 0; i < element.count; ++i) {
      for (const Property& property : element.properties) {
        if (!property.is_list) {
          value(property.type, "faces");
          continue;
        }
        const std::size_t n = list_length(property, "faces");
        indices.resize(n);
        for (auto& index : indices) {
          const double v = value(property.type, "faces");
          if (!(v >= 0 && v < 4294967296.0)) fail("a face index " + std::to_string(v) + " is not a vertex index");
          index = static_cast<std::uint32_t>(v);
        }
        if (property.name != "vertex_indices" && property.name != "vertex_index") continue;
        for (std::size_t k = 1; k + 1 < indices.size(); ++k)
          mesh.triangles.push_back({indices[0], indices[k], indices[k + 1]});
      }
    }
  }

  void skip(const Element& element) {
    for (std::uint64_t i = 0; i < element.count; ++i) {
      for (const Property& property : element.properties) {
        const std::size_t n = property.is_list ? list_length(property, element.name.c_str()) : 1;
        for (std::size_t j = 0; j < n; ++j) value(property.type, element.name.c_str());
      }
    }
  }

  std::istream& in_;
  std::string path_;
  std::uint64_t file_bytes_ = 0;
  Format format_ = Format::ascii;
  std::vector<Element> elements_;
};

}  // namespace

PlyMesh read_ply(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot open");
  in.seekg(0, std::ios::end);
  const auto bytes = static_cast<std::uint64_t>(in.tellg());
  in.seekg(0);
  return Reader(in, bytes, path).read();
}

PlyMesh read_ply_bytes(std::string_view bytes, const std::string& name) {
  std::istringstream in{std::string(bytes), std::ios::binary};
  return Reader(in, bytes.size(), name).read();
}

std::string ply_header(PlyEncoding encoding, std::uint64_t vertex_count, std::uint64_t face_count,
                       const std::string& comment, int count_width, std::size_t* count_offset) {
  std::string header = "ply\nformat ";
  header += encoding == PlyEncoding::ascii ? "ascii 1.0\n" : "binary_little_endian 1.0\n";
  if (!comment.empty()) header += "comment " + comment + "\n";
  header += "element vertex ";
  if (count_offset) *count_offset = header.size();
  std::string count = std::to_string(vertex_count);
  if (count_width > 0 && static_cast<int>(count.size()) < count_width) count.insert(0, count_width - count.size(), '0');
  header += count + "\n";
  const char* type = encoding == PlyEncoding::binary_float64 ? "double" : "float";
  for (const char* axis : {"x", "y", "z"}) header += std::string("property ") + type + " " + axis + "\n";
  if (face_count > 0) {
    header += "element face " + std::to_string(face_count) + "\nproperty list uchar int vertex_indices\n";
  }
  return header + "end_header\n";
}

void write_ply(const std::string& path, const PlyMesh& mesh, PlyEncoding encoding, const std::string& comment) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error("cannot write " + path + ": " + std::strerror(errno));
  out << ply_header(encoding, mesh.vertices.size(), mesh.triangles.size(), comment);
  static_assert(std::endian::native == std::endian::little, "the binary PLY writer assumes a little-endian host");
  if (encoding == PlyEncoding::ascii) {
    out.precision(9);
    for (const auto& v : mesh.vertices) out << v[0] << ' ' << v[1] << ' ' << v[2] << '\n';
    for (const auto& t : mesh.triangles) out << "3 " << t[0] << ' ' << t[1] << ' ' << t[2] << '\n';
  } else {
    for (const auto& v : mesh.vertices) {
      if (encoding == PlyEncoding::binary_float64) {
        out.write(reinterpret_cast<const char*>(v.data()), 3 * sizeof(double));
      } else {
        const float f[3] = {static_cast<float>(v[0]), static_cast<float>(v[1]), static_cast<float>(v[2])};
        out.write(reinterpret_cast<const char*>(f), sizeof f);
      }
    }
    for (const auto& t : mesh.triangles) {
      const unsigned char three = 3;
      out.write(reinterpret_cast<const char*>(&three), 1);
      const std::int32_t indices[3] = {static_cast<std::int32_t>(t[0]), static_cast<std::int32_t>(t[1]),
                                       static_cast<std::int32_t>(t[2])};
      out.write(reinterpret_cast<const char*>(indices), sizeof indices);
    }
  }
  if (!out.flush()) throw std::runtime_error("error writing " + path + ": " + std::strerror(errno));
}

}  // namespace scancell::base
