#pragma once
// Triangle meshes for the scene, loaded from STL (binary or ASCII) or PLY (ASCII or binary little-endian,
// vertex x/y/z and a face list), with a bounding-volume hierarchy for ray casts and nearest-surface queries.
// Hand-written rather than Debian's Embree: Embree is not among the project's packages, and the renderer
// casts only a few thousand rays per frame, for which a median-split BVH in double precision is ample.

#include <array>
#include <cstdint>
#include <filesystem>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "simulators/scene_shapes.h"

namespace scancell::simulators {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;
  // Throws std::invalid_argument for an unreadable file, an unknown format, or indices out of range.
  static TriangleMesh load(const std::filesystem::path& path);
  void Check() const;
};

class TriangleMeshShape final : public Shape {
 public:
  explicit TriangleMeshShape(TriangleMesh mesh);
  std::optional<ShapeHit> intersect(const ShapeRay& ray, double min_distance, double max_distance) const override;
  // Unsigned distance to the nearest triangle.
  double surface_distance(const Eigen::Vector3d& point) const override;
  std::string kind() const override { return "mesh"; }
  const TriangleMesh& mesh() const { return mesh_; }

 private:
  struct Node {
    Eigen::Vector3d low = Eigen::Vector3d::Zero();
    Eigen::Vector3d high = Eigen::Vector3d::Zero();
    std::uint32_t first = 0;  // leaf: first triangle in order_; inner: index of the right child
    std::uint32_t count = 0;  // leaf: triangle count; 0 for inner nodes (left child = this node + 1)
  };
  std::uint32_t build(std::uint32_t first, std::uint32_t count);
  TriangleMesh mesh_;
  std::vector<std::uint32_t> order_;
  std::vector<Eigen::Vector3d> centroids_;
  std::vector<Node> nodes_;
};

}  // namespace scancell::simulators
