#include "simulators/triangle_mesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>

#include "optics/reference_scanner.h"
#include "simulators/scene_config.h"
#include "simulators/stripe_renderer.h"
#include "support/temp_directory.h"

namespace scancell::simulators {
namespace {

// A sphere of radius r tessellated as a UV mesh (closed), for comparison with the analytic sphere.
TriangleMesh uv_sphere(double radius, int rings, int segments) {
  TriangleMesh mesh;
  const double pi = 3.14159265358979323846;
  mesh.vertices.push_back({0, 0, radius});
  for (int i = 1; i < rings; ++i) {
    const double polar = pi * i / rings;
    for (int j = 0; j < segments; ++j) {
      const double azimuth = 2 * pi * j / segments;
      mesh.vertices.push_back(radius * Eigen::Vector3d(std::sin(polar) * std::cos(azimuth),
                                                       std::sin(polar) * std::sin(azimuth), std::cos(polar)));
    }
  }
  mesh.vertices.push_back({0, 0, -radius});
  const auto ring = [&](int i, int j) { return static_cast<std::uint32_t>(1 + (i - 1) * segments + (j % segments)); };
  for (int j = 0; j < segments; ++j) mesh.triangles.push_back({0, ring(1, j), ring(1, j + 1)});
  for (int i = 1; i + 1 < rings; ++i) {
    for (int j = 0; j < segments; ++j) {
      mesh.triangles.push_back({ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)});
      mesh.triangles.push_back({ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)});
    }
  }
  const auto bottom = static_cast<std::uint32_t>(mesh.vertices.size() - 1);
  for (int j = 0; j < segments; ++j) mesh.triangles.push_back({ring(rings - 1, j + 1), ring(rings - 1, j), bottom});
  return mesh;
}

void write_ascii_stl(const TriangleMesh& mesh, const std::filesystem::path& path) {
  std::ofstream file(path);
  file << "solid test\n";
  for (const auto& t : mesh.triangles) {
    file << "facet normal 0 0 0\nouter loop\n";
    for (auto index : t)
      file << "vertex " << mesh.vertices[index].x() << ' ' << mesh.vertices[index].y() << ' '
           << mesh.vertices[index].z() << '\n';
    file << "endloop\nendfacet\n";
  }
  file << "endsolid test\n";
}

TEST(TriangleMesh, RayCastsAndDistancesAgreeWithTheAnalyticSphere) {
  const TriangleMesh mesh = uv_sphere(15.0, 60, 120);
  const TriangleMeshShape shape(mesh);
  const SphereShape exact(Eigen::Vector3d::Zero(), 15.0);
  std::mt19937_64 random(3);
  std::uniform_real_distribution<double> offset(-16.0, 16.0);
  int hits = 0;
  for (int i = 0; i < 500; ++i) {
    const ShapeRay ray{Eigen::Vector3d(offset(random), offset(random), 100.0), -Eigen::Vector3d::UnitZ()};
    const auto mesh_hit = shape.intersect(ray, 0.0, 1e9);
    const auto sphere_hit = exact.intersect(ray, 0.0, 1e9);
    const double radial = std::hypot(ray.origin.x(), ray.origin.y());
    if (radial > 14.9 && radial < 15.0) continue;  // the tessellated silhouette lies just inside the sphere's
    ASSERT_EQ(mesh_hit.has_value(), sphere_hit.has_value());
    if (!mesh_hit) continue;
    ++hits;
    // Normal to the surface, a facet of the 60 × 120 tessellation lies within r (1 − cos(π/120)) ≈ 0.005 mm per
    // direction (0.01 mm at a quad's centre) of the sphere; along a grazing ray the gap grows by 1 / cos.
    EXPECT_NEAR(exact.surface_distance(ray.origin + mesh_hit->distance * ray.direction), 0.0, 0.012);
    if (radial < 10.0) {
      EXPECT_NEAR(mesh_hit->distance, sphere_hit->distance, 0.01);
    }
    EXPECT_GT(mesh_hit->normal.z(), 0.0);
  }
  EXPECT_GT(hits, 250);
  EXPECT_NEAR(shape.surface_distance(Eigen::Vector3d(0, 0, 20)), 5.0, 1e-9);
}

TEST(TriangleMesh, LoadsAsciiStlAndAsciiPlyAndRefusesBadFiles) {
  scancell::testing::TempDirectory directory("scancell-mesh");
  const TriangleMesh mesh = uv_sphere(10.0, 8, 16);
  write_ascii_stl(mesh, directory / "ball.stl");
  const TriangleMesh from_stl = TriangleMesh::load(directory / "ball.stl");
  EXPECT_EQ(from_stl.triangles.size(), mesh.triangles.size());
  EXPECT_EQ(from_stl.vertices.size(), mesh.vertices.size()) << "shared corners merged";
  {
    std::ofstream ply(directory / "square.ply");
    ply << "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
           "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 "
           "3\n";
  }
  const TriangleMesh square = TriangleMesh::load(directory / "square.ply");
  EXPECT_EQ(square.triangles.size(), 2u);
  EXPECT_THROW(TriangleMesh::load(directory / "missing.stl"), std::invalid_argument);
  std::ofstream(directory / "bad.obj") << "v 0 0 0\n";
  EXPECT_THROW(TriangleMesh::load(directory / "bad.obj"), std::invalid_argument);
  std::ofstream(directory / "bad.ply")
      << "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nelement face "
         "1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1 2\n";
  EXPECT_THROW(TriangleMesh::load(directory / "bad.ply"), std::invalid_argument);
}

TEST(TriangleMesh, StripeOnAMeshLoadedFromTheSceneMatchesTheAnalyticPlane) {
  scancell::testing::TempDirectory directory("scancell-mesh-scene");
  {
    std::ofstream ply(directory / "plate.ply");
    ply << "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
           "element face 1\nproperty list uchar int vertex_indices\nend_header\n-50 -50 0\n50 -50 0\n50 50 0\n-50 50 "
           "0\n4 0 1 2 3\n";
  }
  std::ofstream(directory / "scene.json") << R"({"objects": [{"name": "plate", "kind": "mesh", "file": "plate.ply"}]})";
  const SceneConfig scene = SceneConfig::load(directory / "scene.json");
  ASSERT_EQ(scene.objects.size(), 1u);
  TriangleMeshShape plate(TriangleMesh::load(scene.objects[0].mesh_file));
  PlaneShape analytic(50, 50);
  const auto camera = scancell::optics::reference_dlt_camera();
  const auto plane = scancell::optics::reference_laser_plane();
  StripeRenderer renderer(camera, plane, scene.laser_origin(), StripeOptions::noiseless());
  Eigen::Isometry3d scanner_from_plate = Eigen::Isometry3d::Identity();
  scanner_from_plate.translation() = Eigen::Vector3d(-3.0, 0.0, -12.0);
  const auto on_mesh = renderer.trace_stripe({PlacedShape{&plate, scanner_from_plate}});
  const auto on_plane = renderer.trace_stripe({PlacedShape{&analytic, scanner_from_plate}});
  ASSERT_GT(on_mesh.size(), 900u);
  ASSERT_EQ(on_mesh.size(), on_plane.size());
  for (std::size_t i = 0; i < on_mesh.size(); ++i) {
    EXPECT_EQ(on_mesh[i].row, on_plane[i].row);
    EXPECT_NEAR((on_mesh[i].point_scanner_mm - on_plane[i].point_scanner_mm).norm(), 0.0, 1e-9);
  }
}

}  // namespace
}  // namespace scancell::simulators
