#include "simulators/triangle_mesh.h"

#include "base/ply_file.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <tuple>

namespace scancell::simulators {

namespace {

constexpr std::uint32_t kLeafTriangles = 4;

[[noreturn]] void fail(const std::filesystem::path& path, const std::string& problem) {
  throw std::invalid_argument("mesh " + path.string() + ": " + problem);
}

std::string lower_extension(const std::filesystem::path& path) {
  std::string extension = path.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  return extension;
}

// Merges STL's per-triangle vertices that are bitwise equal.
struct VertexKey {
  float x, y, z;
  bool operator<(const VertexKey& other) const { return std::tie(x, y, z) < std::tie(other.x, other.y, other.z); }
};

TriangleMesh load_stl(const std::filesystem::path& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) fail(path, "cannot be read");
  const std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
  std::vector<Eigen::Vector3f> corners;
  std::uint32_t count = 0;
  if (bytes.size() >= 84) std::memcpy(&count, bytes.data() + 80, 4);
  if (bytes.size() >= 84 && bytes.size() == 84 + static_cast<std::size_t>(count) * 50) {
    for (std::uint32_t i = 0; i < count; ++i) {
      const char* record = bytes.data() + 84 + static_cast<std::size_t>(i) * 50 + 12;  // skip the normal
      for (int corner = 0; corner < 3; ++corner) {
        float xyz[3];
        std::memcpy(xyz, record + corner * 12, 12);
        corners.emplace_back(xyz[0], xyz[1], xyz[2]);
      }
    }
  } else {
    std::istringstream text(bytes);
    std::string word;
    if (!(text >> word) || word != "solid") fail(path, "is neither binary STL nor ASCII STL");
    while (text >> word) {
      if (word != "vertex") continue;
      float x, y, z;
      if (!(text >> x >> y >> z)) fail(path, "bad vertex line");
      corners.emplace_back(x, y, z);
    }
    if (corners.size() % 3 != 0) fail(path, "vertex count is not a multiple of 3");
  }
  TriangleMesh mesh;
  std::map<VertexKey, std::uint32_t> index;
  for (std::size_t i = 0; i < corners.size(); i += 3) {
    std::array<std::uint32_t, 3> triangle{};
    for (int corner = 0; corner < 3; ++corner) {
      const Eigen::Vector3f& v = corners[i + corner];
      const auto [it, inserted] =
          index.emplace(VertexKey{v.x(), v.y(), v.z()}, static_cast<std::uint32_t>(mesh.vertices.size()));
      if (inserted) mesh.vertices.push_back(v.cast<double>());
      triangle[corner] = it->second;
    }
    mesh.triangles.push_back(triangle);
  }
  return mesh;
}

TriangleMesh load_ply(const std::filesystem::path& path) {
  base::PlyMesh ply;
  try {
    ply = base::read_ply(path.string());
  } catch (const std::runtime_error& error) {
    throw std::invalid_argument(std::string("mesh ") + error.what());
  }
  TriangleMesh mesh;
  mesh.vertices.reserve(ply.vertices.size());
  for (const auto& v : ply.vertices) mesh.vertices.emplace_back(v[0], v[1], v[2]);
  mesh.triangles = std::move(ply.triangles);
  return mesh;
}

// Distance from p to the triangle abc (Ericson, Real-Time Collision Detection, 5.1.5).
double point_triangle_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                               const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return (p - a).norm();
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return (p - b).norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + d1 / (d1 - d3) * ab)).norm();
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return (p - c).norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + d2 / (d2 - d6) * ac)).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0)
    return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).norm();
  const double denominator = 1.0 / (va + vb + vc);
  return (p - (a + ab * (vb * denominator) + ac * (vc * denominator))).norm();
}

double box_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& low, const Eigen::Vector3d& high) {
  return (p.cwiseMax(low).cwiseMin(high) - p).norm();
}

}  // namespace

void TriangleMesh::Check() const {
  if (triangles.empty()) throw std::invalid_argument("mesh: no triangles");
  for (const auto& triangle : triangles) {
    for (std::uint32_t index : triangle) {
      if (index >= vertices.size()) throw std::invalid_argument("mesh: a triangle refers to a missing vertex");
    }
  }
  for (const auto& vertex : vertices) {
    if (!vertex.allFinite()) throw std::invalid_argument("mesh: a vertex is not finite");
  }
}

TriangleMesh TriangleMesh::load(const std::filesystem::path& path) {
  const std::string extension = lower_extension(path);
  TriangleMesh mesh;
  if (extension == ".stl")
    mesh = load_stl(path);
  else if (extension == ".ply")
    mesh = load_ply(path);
  else
    fail(path, "unknown format (use .stl or .ply)");
  try {
    mesh.Check();
  } catch (const std::invalid_argument& error) {
    fail(path, error.what());
  }
  return mesh;
}

TriangleMeshShape::TriangleMeshShape(TriangleMesh mesh) : mesh_(std::move(mesh)) {
  mesh_.Check();
  const auto count = static_cast<std::uint32_t>(mesh_.triangles.size());
  order_.resize(count);
  centroids_.resize(count);
  for (std::uint32_t i = 0; i < count; ++i) {
    order_[i] = i;
    const auto& t = mesh_.triangles[i];
    centroids_[i] = (mesh_.vertices[t[0]] + mesh_.vertices[t[1]] + mesh_.vertices[t[2]]) / 3.0;
  }
  nodes_.reserve(2 * count / kLeafTriangles + 2);
  build(0, count);
}

std::uint32_t TriangleMeshShape::build(std::uint32_t first, std::uint32_t count) {
  const auto index = static_cast<std::uint32_t>(nodes_.size());
  nodes_.push_back({});
  Eigen::Vector3d low = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d high = -low;
  Eigen::Vector3d centroid_low = low, centroid_high = high;
  for (std::uint32_t i = first; i < first + count; ++i) {
    for (std::uint32_t vertex : mesh_.triangles[order_[i]]) {
      low = low.cwiseMin(mesh_.vertices[vertex]);
      high = high.cwiseMax(mesh_.vertices[vertex]);
    }
    centroid_low = centroid_low.cwiseMin(centroids_[order_[i]]);
    centroid_high = centroid_high.cwiseMax(centroids_[order_[i]]);
  }
  nodes_[index].low = low;
  nodes_[index].high = high;
  if (count <= kLeafTriangles) {
    nodes_[index].first = first;
    nodes_[index].count = count;
    return index;
  }
  int axis = 0;
  (centroid_high - centroid_low).maxCoeff(&axis);
  const std::uint32_t middle = first + count / 2;
  std::nth_element(order_.begin() + first, order_.begin() + middle, order_.begin() + first + count,
                   [&](std::uint32_t a, std::uint32_t b) { return centroids_[a][axis] < centroids_[b][axis]; });
  // The left child is the next node; the right child follows the left one's whole subtree.
  build(first, middle - first);
  const std::uint32_t right = build(middle, first + count - middle);
  nodes_[index].first = right;
  nodes_[index].count = 0;
  return index;
}

std::optional<ShapeHit> TriangleMeshShape::intersect(const ShapeRay& ray, double min_distance,
                                                     double max_distance) const {
  const Eigen::Vector3d inverse = ray.direction.cwiseInverse();
  auto box_hit = [&](const Node& node, double limit) {
    double t0 = min_distance, t1 = limit;
    for (int axis = 0; axis < 3; ++axis) {
      double near = (node.low[axis] - ray.origin[axis]) * inverse[axis];
      double far = (node.high[axis] - ray.origin[axis]) * inverse[axis];
      if (near > far) std::swap(near, far);
      t0 = std::max(t0, near);
      t1 = std::min(t1, far);
      if (t0 > t1) return false;
    }
    return true;
  };
  std::optional<ShapeHit> best;
  double limit = max_distance;
  std::uint32_t stack[64];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const std::uint32_t index = stack[--top];
    const Node& node = nodes_[index];
    if (!box_hit(node, limit)) continue;
    if (node.count == 0) {
      if (top + 2 > 64) break;    // deeper than any median-split tree of < 2^32 triangles
      stack[top++] = node.first;  // right
      stack[top++] = index + 1;   // left
      continue;
    }
    for (std::uint32_t i = node.first; i < node.first + node.count; ++i) {
      // Möller–Trumbore.
      const auto& t = mesh_.triangles[order_[i]];
      const Eigen::Vector3d& a = mesh_.vertices[t[0]];
      const Eigen::Vector3d e1 = mesh_.vertices[t[1]] - a, e2 = mesh_.vertices[t[2]] - a;
      const Eigen::Vector3d p = ray.direction.cross(e2);
      const double determinant = e1.dot(p);
      if (std::abs(determinant) < 1e-15) continue;
      const double inverse_determinant = 1.0 / determinant;
      const Eigen::Vector3d s = ray.origin - a;
      const double u = s.dot(p) * inverse_determinant;
      if (u < 0.0 || u > 1.0) continue;
      const Eigen::Vector3d q = s.cross(e1);
      const double v = ray.direction.dot(q) * inverse_determinant;
      if (v < 0.0 || u + v > 1.0) continue;
      const double distance = e2.dot(q) * inverse_determinant;
      if (distance > min_distance && distance < limit) {
        limit = distance;
        Eigen::Vector3d normal = e1.cross(e2).normalized();
        if (normal.dot(ray.direction) > 0) normal = -normal;
        best = ShapeHit{distance, normal};
      }
    }
  }
  return best;
}

double TriangleMeshShape::surface_distance(const Eigen::Vector3d& point) const {
  double best = std::numeric_limits<double>::infinity();
  std::vector<std::uint32_t> stack{0};
  while (!stack.empty()) {
    const std::uint32_t index = stack.back();
    const Node& node = nodes_[index];
    stack.pop_back();
    if (box_distance(point, node.low, node.high) >= best) continue;
    if (node.count == 0) {
      stack.push_back(node.first);
      stack.push_back(index + 1);
      continue;
    }
    for (std::uint32_t i = node.first; i < node.first + node.count; ++i) {
      const auto& t = mesh_.triangles[order_[i]];
      best = std::min(best,
                      point_triangle_distance(point, mesh_.vertices[t[0]], mesh_.vertices[t[1]], mesh_.vertices[t[2]]));
    }
  }
  return best;
}

}  // namespace scancell::simulators
