#pragma once
// The surfaces of the simulated scene, each in its own object frame, with exact ray intersection: spheres,
// bounded planes (rectangles and discs), the paper's hole-grid calibration block (a plane with through
// holes), a smooth freeform height field (the large mould, known analytically so a scan can be scored
// against it) and triangle meshes (STL/PLY files) through a bounding-volume hierarchy.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace scancell::simulators {

struct ShapeRay {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // unit length
};

struct ShapeHit {
  double distance = 0.0;                              // along the ray, mm
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, facing the ray's origin
};

class Shape {
 public:
  virtual ~Shape() = default;
  // The first intersection with distance in (min_distance, max_distance), in the object frame.
  virtual std::optional<ShapeHit> intersect(const ShapeRay& ray, double min_distance, double max_distance) const = 0;
  // Distance of a point (object frame) to the true surface, signed where the shape has an inside; used by
  // tests and for scoring clouds against the truth.
  virtual double surface_distance(const Eigen::Vector3d& point) const = 0;
  // Whether a point on the surface is lit by the illumination as bright material (false in a hole).
  virtual double albedo_at(const Eigen::Vector3d& /*point*/) const { return 1.0; }
  virtual std::string kind() const = 0;
};

class SphereShape final : public Shape {
 public:
  SphereShape(const Eigen::Vector3d& centre_mm, double radius_mm);
  std::optional<ShapeHit> intersect(const ShapeRay& ray, double min_distance, double max_distance) const override;
  double surface_distance(const Eigen::Vector3d& point) const override { return (point - centre_).norm() - radius_; }
  std::string kind() const override { return "sphere"; }
  const Eigen::Vector3d& centre() const { return centre_; }
  double radius() const { return radius_; }

 private:
  Eigen::Vector3d centre_;
  double radius_;
};

// The plane z = 0 of the object frame, bounded by a rectangle |x| <= half_x, |y| <= half_y, or by a disc of
// `radius` (when radius > 0). Seen from both sides.
class PlaneShape final : public Shape {
 public:
  PlaneShape(double half_x_mm, double half_y_mm, double radius_mm = 0.0);
  std::optional<ShapeHit> intersect(const ShapeRay& ray, double min_distance, double max_distance) const override;
  double surface_distance(const Eigen::Vector3d& point) const override { return point.z(); }
  std::string kind() const override { return "plane"; }

 protected:
  bool inside(double x, double y) const;
  double half_x_, half_y_, radius_;
};

// The calibration block (paper 4.1): a plate whose front face is z = 0, with a grid of `rows` × `columns`
// through holes of `hole_radius` at `pitch`, the first hole's centre at the origin, x along the columns and
// y along the rows; the plate extends `margin` beyond the outer holes.
struct HoleGrid {
  int rows = 9;
  int columns = 9;
  double pitch_mm = 4.0;
  double hole_radius_mm = 0.8;
  double margin_mm = 4.0;
  // Centre of hole (row, column) in the block frame.
  Eigen::Vector3d hole_centre(int row, int column) const { return {column * pitch_mm, row * pitch_mm, 0.0}; }
  void Check() const;
};

class HoleBlockShape final : public Shape {
 public:
  explicit HoleBlockShape(const HoleGrid& grid);
  std::optional<ShapeHit> intersect(const ShapeRay& ray, double min_distance, double max_distance) const override;
  double surface_distance(const Eigen::Vector3d& point) const override { return point.z(); }
  double albedo_at(const Eigen::Vector3d& point) const override;
  std::string kind() const override { return "hole_block"; }
  const HoleGrid& grid() const { return grid_; }
  // Distance (mm) from a point of the face to the nearest hole's rim: negative inside a hole.
  double distance_to_hole_rim(double x, double y) const;

 private:
  bool on_plate(double x, double y) const;
  HoleGrid grid_;
};

// A smooth freeform surface over a rectangle, z = h(x, y) with
//   h = Σ_k a_k exp(−((x − x_k)² + (y − y_k)²) / (2 s_k²)) + w_a sin(2π x / w_λ + w_φ) cos(π y / (2 half_y))
// for |x| <= half_x, |y| <= half_y (the top of the mould; its sides are not modelled). Intersection by
// Lipschitz-bounded stepping (safe for the first root) then Newton.
struct FreeformSurface {
  struct Bump {
    double amplitude_mm = 0.0, x_mm = 0.0, y_mm = 0.0, sigma_mm = 1.0;
  };
  double half_x_mm = 750.0;
  double half_y_mm = 150.0;
  std::vector<Bump> bumps;
  double wave_amplitude_mm = 0.0;
  double wave_length_mm = 500.0;
  double wave_phase_rad = 0.0;

  double height(double x, double y) const;
  Eigen::Vector2d gradient(double x, double y) const;
  // Upper bounds of |h| and |∇h| over the rectangle (from the parameters, not sampled).
  double height_bound() const;
  double slope_bound() const;
  void Check() const;
};

class FreeformShape final : public Shape {
 public:
  explicit FreeformShape(const FreeformSurface& surface);
  std::optional<ShapeHit> intersect(const ShapeRay& ray, double min_distance, double max_distance) const override;
  // Vertical distance to the surface (a good approximation of the normal distance where slopes are small).
  double surface_distance(const Eigen::Vector3d& point) const override;
  std::string kind() const override { return "freeform"; }
  const FreeformSurface& surface() const { return surface_; }

 private:
  FreeformSurface surface_;
  double height_bound_;
  double slope_bound_;
};

}  // namespace scancell::simulators
