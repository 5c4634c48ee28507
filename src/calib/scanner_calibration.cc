#include "calib/scanner_calibration.h"

#include <ceres/autodiff_cost_function.h>
#include <ceres/covariance.h>
#include <ceres/loss_function.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/sphere_manifold.h>

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <sstream>
#include <stdexcept>

namespace scancell::calib {
namespace {

using optics::CameraModel;
using optics::DltCameraModel;
using optics::DltDistortion;
using optics::OpenCvCameraModel;
using optics::OpenCvDistortion;
using optics::PinholeIntrinsics;

// The paper's distortion coefficients are per pixel^2, ^4, ^6 (k1 ~ 1e-8, k2 ~ 1e-15): badly scaled for
// the solver. Inside the refinement they are taken on pixel offsets divided by this, so every parameter
// is of order 1e-4 .. 1.
constexpr double kDistortionScalePx = 1000.0;

// Reprojection of one hole (paper eq. 9 generalised): the block point at its stage position through the
// block pose, the pinhole and the distortion, minus the observed centroid.
template <CameraModelKind kModel>
struct HoleReprojectionCost {
  HoleReprojectionCost(const Eigen::Vector2d& observed_px, const Eigen::Vector2d& hole_mm, double stage_mm)
      : observed_px(observed_px), hole_mm(hole_mm), stage_mm(stage_mm) {}

  template <typename T>
  bool operator()(const T* intrinsics, const T* distortion, const T* rotation_xyzw, const T* translation,
                  const T* stage_direction, T* residuals) const {
    const Eigen::Matrix<T, 3, 1> block(T(hole_mm.x()) + stage_mm * stage_direction[0],
                                       T(hole_mm.y()) + stage_mm * stage_direction[1], stage_mm * stage_direction[2]);
    const Eigen::Map<const Eigen::Quaternion<T>> rotation(rotation_xyzw);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> shift(translation);
    const Eigen::Matrix<T, 3, 1> camera = rotation * block + shift;
    const T x = camera.x() / camera.z(), y = camera.y() / camera.z();
    const T &fx = intrinsics[0], &fy = intrinsics[1], &cx = intrinsics[2], &cy = intrinsics[3];
    T u, v;
    if constexpr (kModel == CameraModelKind::kDlt) {
      // Paper eq. (7)–(8) on scaled pixel offsets; order k1, k2, k3, p1, p2.
      const T X = fx * x / kDistortionScalePx, Y = fy * y / kDistortionScalePx;
      const T r = X * X + Y * Y;
      const T radial = r * (distortion[0] + r * (distortion[1] + r * distortion[2]));
      const T dx = X * radial + distortion[3] * (T(2) * X * X + r) + distortion[4] * (T(2) * X * Y);
      const T dy = Y * radial + distortion[3] * (T(2) * X * Y) + distortion[4] * (T(2) * Y * Y + r);
      u = fx * x + cx + kDistortionScalePx * dx;
      v = fy * y + cy + kDistortionScalePx * dy;
    } else {
      // OpenCV's model; order k1, k2, p1, p2, k3.
      const T r2 = x * x + y * y;
      const T radial = T(1) + r2 * (distortion[0] + r2 * (distortion[1] + r2 * distortion[4]));
      const T xd = x * radial + T(2) * distortion[2] * x * y + distortion[3] * (r2 + T(2) * x * x);
      const T yd = y * radial + distortion[2] * (r2 + T(2) * y * y) + T(2) * distortion[3] * x * y;
      u = fx * xd + cx;
      v = fy * yd + cy;
    }
    residuals[0] = u - observed_px.x();
    residuals[1] = v - observed_px.y();
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::Vector2d& observed_px, const Eigen::Vector2d& hole_mm,
                                     double stage_mm) {
    return new ceres::AutoDiffCostFunction<HoleReprojectionCost, 2, 4, 5, 4, 3, 3>(
        new HoleReprojectionCost(observed_px, hole_mm, stage_mm));
  }

  Eigen::Vector2d observed_px;
  Eigen::Vector2d hole_mm;
  double stage_mm;
};

// A prior on the stage direction: its deviation from the block's normal, in radians, over the mechanical
// tolerance. In the scanner's near fronto-parallel geometry the stage direction's tilt and the principal
// point are confounded to first order (both move the point the grid converges to as the depth changes),
// so without it a free stage direction leaves the principal point several pixels off at 0.05 px noise.
struct StageDirectionPrior {
  explicit StageDirectionPrior(double sigma_rad) : sigma_rad(sigma_rad) {}
  template <typename T>
  bool operator()(const T* direction, T* residuals) const {
    residuals[0] = direction[0] / (direction[2] * sigma_rad);
    residuals[1] = direction[1] / (direction[2] * sigma_rad);
    return true;
  }
  static ceres::CostFunction* Create(double sigma_rad) {
    return new ceres::AutoDiffCostFunction<StageDirectionPrior, 2, 3>(new StageDirectionPrior(sigma_rad));
  }
  double sigma_rad;
};

struct Correspondences {
  std::vector<Eigen::Vector3d> points_mm;
  std::vector<Eigen::Vector2d> pixels;
};

Correspondences correspondences(const std::vector<TargetView>& targets, double pitch_mm,
                                const Eigen::Vector3d& stage_direction) {
  Correspondences result;
  for (const auto& view : targets) {
    for (const auto& hole : view.holes) {
      result.points_mm.push_back(hole_position_mm(hole, view.stage_position_mm, pitch_mm, stage_direction));
      result.pixels.push_back(hole.pixel);
    }
  }
  return result;
}

std::unique_ptr<CameraModel> make_camera(CameraModelKind kind, const PinholeIntrinsics& intrinsics,
                                         const double* distortion, const Eigen::Isometry3d& camera_from_scanner,
                                         const optics::ImageSize& image_size) {
  if (kind == CameraModelKind::kDlt) {
    DltDistortion d;
    d.k1 = distortion[0] / std::pow(kDistortionScalePx, 2);
    d.k2 = distortion[1] / std::pow(kDistortionScalePx, 4);
    d.k3 = distortion[2] / std::pow(kDistortionScalePx, 6);
    d.p1 = distortion[3] / kDistortionScalePx;
    d.p2 = distortion[4] / kDistortionScalePx;
    return std::make_unique<DltCameraModel>(intrinsics, d, camera_from_scanner, image_size);
  }
  OpenCvDistortion d;
  d.k1 = distortion[0];
  d.k2 = distortion[1];
  d.p1 = distortion[2];
  d.p2 = distortion[3];
  d.k3 = distortion[4];
  return std::make_unique<OpenCvCameraModel>(intrinsics, d, camera_from_scanner, image_size);
}

double block_depth_mm(double stage_position_mm, const Eigen::Vector3d& stage_direction) {
  return stage_position_mm * stage_direction.z();
}

// The refinement's parameters in one ambient vector, in the order of kCameraParameterBlocks: the intrinsics
// (4), the distortion (5), camera_from_scanner's rotation (quaternion coefficients x y z w) and translation
// (3), and the stage direction (3). A vector of this layout is turned back into a camera by
// camera_from_parameters (the quaternion and the direction normalised).
constexpr int kCameraParameterCount = 19;
using CameraParameters = Eigen::Matrix<double, kCameraParameterCount, 1>;
using CameraCovariance = Eigen::Matrix<double, kCameraParameterCount, kCameraParameterCount>;
constexpr int kCameraBlockSizes[5] = {4, 5, 4, 3, 3};

// Fills the report's 1σ fields of the camera (see calibrate_scanner) and returns the joint covariance of
// every parameter (ambient, scaled by the residuals' variance), or says why it could not.
std::optional<CameraCovariance> estimate_uncertainty(ceres::Problem& problem,
                                                     const std::vector<ceres::ResidualBlockId>& hole_blocks,
                                                     ceres::ResidualBlockId prior_block,
                                                     const ScannerCalibrationOptions& options,
                                                     const std::array<double*, 5>& blocks_in_order,
                                                     ScannerCalibrationReport& report) {
  double* intrinsics = blocks_in_order[0];
  double* stage_direction = blocks_in_order[4];
  std::vector<double*> parameter_blocks;
  problem.GetParameterBlocks(&parameter_blocks);
  int free_parameters = 0;
  for (double* block : parameter_blocks) {
    if (!problem.IsParameterBlockConstant(block)) free_parameters += problem.ParameterBlockTangentSize(block);
  }
  const int redundancy = 2 * static_cast<int>(hole_blocks.size()) - free_parameters;
  if (redundancy <= 0) {
    report.uncertainty_note = "no redundancy: as many parameters as hole coordinates";
    return std::nullopt;
  }
  ceres::Problem::EvaluateOptions evaluate;
  evaluate.residual_blocks = hole_blocks;
  double hole_cost = 0.0;
  problem.Evaluate(evaluate, &hole_cost, nullptr, nullptr, nullptr);
  const double variance = 2.0 * hole_cost / redundancy;  // px²
  if (prior_block != nullptr && variance > 0.0) {
    problem.RemoveResidualBlock(prior_block);
    problem.AddResidualBlock(StageDirectionPrior::Create(options.stage_direction_prior_rad / std::sqrt(variance)),
                             nullptr, stage_direction);
  }
  ceres::Covariance::Options covariance_options;
  covariance_options.algorithm_type = ceres::DENSE_SVD;  // small, and tolerant of a weakly conditioned block
  ceres::Covariance covariance(covariance_options);
  // Every pair of blocks: the laser plane and the scanned points need the cross terms too. A block held
  // constant (the stage direction when it is not refined) has zero covariance.
  std::vector<std::pair<const double*, const double*>> blocks;
  for (std::size_t i = 0; i < blocks_in_order.size(); ++i) {
    for (std::size_t j = i; j < blocks_in_order.size(); ++j)
      blocks.emplace_back(blocks_in_order[i], blocks_in_order[j]);
  }
  if (!covariance.Compute(blocks, &problem)) {
    report.uncertainty_note =
        "the Jacobian is rank-deficient at the solution: some parameter is not determined by the data";
    return std::nullopt;
  }
  CameraCovariance joint = CameraCovariance::Zero();
  for (int i = 0, row = 0; i < 5; row += kCameraBlockSizes[i], ++i) {
    for (int j = i, column = row; j < 5; column += kCameraBlockSizes[j], ++j) {
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> block(kCameraBlockSizes[i],
                                                                                   kCameraBlockSizes[j]);
      covariance.GetCovarianceBlock(blocks_in_order[i], blocks_in_order[j], block.data());
      joint.block(row, column, kCameraBlockSizes[i], kCameraBlockSizes[j]) = block;
      joint.block(column, row, kCameraBlockSizes[j], kCameraBlockSizes[i]) = block.transpose();
    }
  }
  joint *= variance;
  // The DLT model's coefficients are refined in pixel-scaled units (kDistortionScalePx): report them in
  // the model's own, as the file writes them.
  const double dlt_scale[5] = {std::pow(kDistortionScalePx, 2), std::pow(kDistortionScalePx, 4),
                               std::pow(kDistortionScalePx, 6), kDistortionScalePx, kDistortionScalePx};
  for (int i = 0; i < 5; ++i) {
    report.distortion_sigma(i) =
        std::sqrt(std::max(0.0, joint(4 + i, 4 + i))) / (options.model == CameraModelKind::kDlt ? dlt_scale[i] : 1.0);
  }
  double intrinsics_covariance[16];
  covariance.GetCovarianceBlock(intrinsics, intrinsics, intrinsics_covariance);
  for (int i = 0; i < 4; ++i)
    report.intrinsics_sigma_px(i) = std::sqrt(std::max(0.0, variance * intrinsics_covariance[5 * i]));
  if (options.refine_stage_direction) {
    // The ambient 3x3 block of a unit vector: its trace is the variance of the direction's angle (the
    // tangent-space block is not, Ceres' SphereManifold moves by half the tangent step's length).
    double direction_covariance[9];
    covariance.GetCovarianceBlock(stage_direction, stage_direction, direction_covariance);
    const double trace = direction_covariance[0] + direction_covariance[4] + direction_covariance[8];
    report.stage_tilt_sigma_rad = std::sqrt(std::max(0.0, variance * trace));
  }
  report.uncertainty_estimated = true;
  return joint;
}

}  // namespace

const char* to_string(CameraModelKind kind) { return kind == CameraModelKind::kDlt ? "dlt" : "opencv"; }

CameraModelKind camera_model_kind_from_string(const std::string& name) {
  if (name == "dlt") return CameraModelKind::kDlt;
  if (name == "opencv") return CameraModelKind::kOpenCv;
  throw std::invalid_argument("camera model must be \"dlt\" or \"opencv\", not \"" + name + "\"");
}

void ScannerCalibrationOptions::Check() const {
  if (!(hole_pitch_mm > 0.0) || !std::isfinite(hole_pitch_mm)) {
    throw std::invalid_argument("scanner calibration: hole_pitch_mm must be positive");
  }
  if (!(huber_px >= 0.0) || max_iterations < 1 || !(stage_direction_prior_rad >= 0.0)) {
    throw std::invalid_argument(
        "scanner calibration: huber_px >= 0, stage_direction_prior_rad >= 0 and max_iterations >= 1");
  }
  laser_plane.Check();
}

Eigen::Vector3d hole_position_mm(const HoleObservation& hole, double stage_position_mm, double pitch_mm,
                                 const Eigen::Vector3d& stage_direction) {
  return Eigen::Vector3d(hole.column * pitch_mm, hole.row * pitch_mm, 0.0) + stage_position_mm * stage_direction;
}

optics::DltMatrix solve_normalised_dlt(const std::vector<Eigen::Vector3d>& points_mm,
                                       const std::vector<Eigen::Vector2d>& pixels) {
  const size_t count = points_mm.size();
  if (count != pixels.size()) throw std::invalid_argument("DLT: one pixel per point");
  if (count < 6) throw std::invalid_argument("DLT: needs at least 6 point pairs");
  // Hartley's normalisation: centroid to the origin, mean distance sqrt(3) (3D) and sqrt(2) (2D).
  Eigen::Vector3d centroid3 = Eigen::Vector3d::Zero();
  Eigen::Vector2d centroid2 = Eigen::Vector2d::Zero();
  for (size_t i = 0; i < count; ++i) {
    centroid3 += points_mm[i];
    centroid2 += pixels[i];
  }
  centroid3 /= static_cast<double>(count);
  centroid2 /= static_cast<double>(count);
  double spread3 = 0.0, spread2 = 0.0;
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < count; ++i) {
    spread3 += (points_mm[i] - centroid3).norm();
    spread2 += (pixels[i] - centroid2).norm();
    scatter += (points_mm[i] - centroid3) * (points_mm[i] - centroid3).transpose();
  }
  const Eigen::Vector3d scatter_values = Eigen::JacobiSVD<Eigen::Matrix3d>(scatter).singularValues();
  if (!(scatter_values(2) > 1e-8 * scatter_values(0))) {
    throw std::invalid_argument(
        "DLT: the calibration points are coplanar: use target images at two or more stage positions "
        "spanning the depth of field");
  }
  const double scale3 = std::sqrt(3.0) * count / spread3, scale2 = std::sqrt(2.0) * count / spread2;
  Eigen::Matrix4d normalise3 = Eigen::Matrix4d::Identity();
  normalise3.topLeftCorner<3, 3>() *= scale3;
  normalise3.topRightCorner<3, 1>() = -scale3 * centroid3;
  Eigen::Matrix3d normalise2 = Eigen::Matrix3d::Identity();
  normalise2.topLeftCorner<2, 2>() *= scale2;
  normalise2.topRightCorner<2, 1>() = -scale2 * centroid2;

  Eigen::MatrixXd design(2 * count, 12);
  for (size_t i = 0; i < count; ++i) {
    const Eigen::Vector4d point = normalise3 * points_mm[i].homogeneous();
    const Eigen::Vector3d pixel = normalise2 * pixels[i].homogeneous();
    const auto row = static_cast<Eigen::Index>(2 * i);
    design.row(row) << point.transpose(), Eigen::RowVector4d::Zero(), -pixel.x() * point.transpose();
    design.row(row + 1) << Eigen::RowVector4d::Zero(), point.transpose(), -pixel.y() * point.transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(design, Eigen::ComputeFullV);
  const Eigen::VectorXd solution = svd.matrixV().col(11);
  optics::DltMatrix normalised;
  normalised << solution.segment<4>(0).transpose(), solution.segment<4>(4).transpose(),
      solution.segment<4>(8).transpose();
  optics::DltMatrix dlt = normalise2.inverse() * normalised * normalise3;
  // The free sign: the points must lie in front of the camera.
  double depth_sum = 0.0;
  for (const auto& point : points_mm) depth_sum += dlt.row(2).dot(point.homogeneous());
  if (depth_sum < 0.0) dlt = -dlt;
  return dlt / std::abs(dlt(2, 3));
}

ReprojectionStatistics reprojection_statistics(const CameraModel& camera, const std::vector<TargetView>& targets,
                                               double pitch_mm, const Eigen::Vector3d& stage_direction) {
  ReprojectionStatistics stats;
  double sum_squares = 0.0;
  for (const auto& view : targets) {
    for (const auto& hole : view.holes) {
      const auto projected = camera.project(hole_position_mm(hole, view.stage_position_mm, pitch_mm, stage_direction));
      const double error = projected ? (*projected - hole.pixel).norm() : std::numeric_limits<double>::infinity();
      sum_squares += error * error;
      stats.max_px = std::max(stats.max_px, error);
      ++stats.points;
    }
  }
  stats.rms_px = stats.points > 0 ? std::sqrt(sum_squares / stats.points) : 0.0;
  return stats;
}

namespace {

// Laser points: each stripe pixel's ray meets the block's plane Z = s · d_z at its stage position. A
// pixel whose ray misses the block plane is left out; `pixels` and `block_depths` keep step with `points`.
struct LaserPoints {
  std::vector<Eigen::Vector3d> points;
  std::vector<double> block_depths;
  std::vector<Eigen::Vector2d> pixels;
};

LaserPoints laser_points(const CameraModel& camera, const Eigen::Vector3d& stage_direction,
                         const std::vector<LaserView>& lasers) {
  LaserPoints out;
  for (const auto& view : lasers) {
    const double depth_mm = block_depth_mm(view.stage_position_mm, stage_direction);
    for (const auto& pixel : view.stripe_pixels) {
      const optics::Ray3 ray = camera.ray_from_pixel(pixel);
      if (!(std::abs(ray.direction.z()) > 1e-9)) continue;
      const double distance = (depth_mm - ray.origin_mm.z()) / ray.direction.z();
      if (!(distance > 0.0)) continue;
      out.points.push_back(ray.point_at(distance));
      out.block_depths.push_back(depth_mm);
      out.pixels.push_back(pixel);
    }
  }
  return out;
}

}  // namespace

LaserPlaneStatistics fit_laser_plane(const CameraModel& camera, const Eigen::Vector3d& stage_direction,
                                     const std::vector<LaserView>& lasers, const RobustPlaneFitOptions& options) {
  const LaserPoints laser = laser_points(camera, stage_direction, lasers);
  const std::vector<Eigen::Vector3d>& points = laser.points;
  const std::vector<double>& block_depths = laser.block_depths;
  const std::vector<Eigen::Vector2d>& pixels = laser.pixels;
  if (points.size() < 3) throw std::invalid_argument("laser plane: fewer than 3 usable laser points");
  const PlaneFitReport fit = fit_plane_robust(points, options);
  LaserPlaneStatistics stats;
  stats.plane = optics::LaserPlane::from_coefficients(fit.plane.normal.x(), fit.plane.normal.y(), fit.plane.normal.z(),
                                                      fit.plane.offset_mm);
  stats.points = static_cast<int>(points.size());
  stats.inliers = fit.inlier_count;
  stats.inlier_threshold_mm = fit.inlier_threshold_mm;
  // d_n and d_z over the plane fit's inliers.
  double sum_n = 0.0, sum_z = 0.0;
  int count_z = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    const double distance = stats.plane.signed_distance_mm(points[i]);
    if (std::abs(distance) > fit.inlier_threshold_mm) continue;
    sum_n += distance * distance;
    const auto triangulated = optics::triangulate(camera, stats.plane, pixels[i]);
    if (!triangulated) continue;
    const double depth_error = triangulated->z() - block_depths[i];
    sum_z += depth_error * depth_error;
    ++count_z;
  }
  stats.d_n_mm = std::sqrt(sum_n / std::max(1, fit.inlier_count));
  stats.d_z_mm = std::sqrt(sum_z / std::max(1, count_z));
  return stats;
}

namespace {

struct CameraAndDirection {
  std::unique_ptr<CameraModel> camera;
  Eigen::Vector3d stage_direction;
};

CameraAndDirection camera_from_parameters(const CameraParameters& x, CameraModelKind kind,
                                          const optics::ImageSize& image_size) {
  PinholeIntrinsics intrinsics;
  intrinsics.fx_px = x(0);
  intrinsics.fy_px = x(1);
  intrinsics.cx_px = x(2);
  intrinsics.cy_px = x(3);
  const double distortion[5] = {x(4), x(5), x(6), x(7), x(8)};
  const Eigen::Quaterniond rotation(x(12), x(9), x(10), x(11));  // (w, x, y, z) from coefficients x y z w
  Eigen::Isometry3d camera_from_scanner = Eigen::Isometry3d::Identity();
  camera_from_scanner.linear() = rotation.normalized().toRotationMatrix();
  camera_from_scanner.translation() = x.segment<3>(13);
  return {make_camera(kind, intrinsics, distortion, camera_from_scanner, image_size), x.segment<3>(16).normalized()};
}

// A plane near the calibrated one, in three numbers: the normal's tilt along two directions u, v
// perpendicular to the calibrated normal n0, and the signed distance of the centroid c to the plane.
struct PlaneCoordinates {
  Eigen::Vector3d n0, u, v, c;

  Eigen::Vector3d of(const optics::LaserPlane& plane) const {
    const Eigen::Vector3d n = plane.normal.dot(n0) >= 0.0 ? plane.normal : Eigen::Vector3d(-plane.normal);
    const double d = plane.normal.dot(n0) >= 0.0 ? plane.offset_mm : -plane.offset_mm;
    return {n.dot(u), n.dot(v), n.dot(c) + d};
  }
  optics::LaserPlane plane(const Eigen::Vector3d& coordinates) const {
    const Eigen::Vector3d n = (n0 + coordinates(0) * u + coordinates(1) * v).normalized();
    return optics::LaserPlane::from_coefficients(n.x(), n.y(), n.z(), coordinates(2) - n.dot(c));
  }
};

// Central differences of f: R^n → R^m at x, each coordinate stepped by a tenth of its 1σ (a coordinate
// with σ = 0 is not uncertain and keeps a zero column).
template <typename Function>
Eigen::MatrixXd numeric_jacobian(const Eigen::VectorXd& x, const Eigen::VectorXd& sigma, int outputs, Function&& f) {
  Eigen::MatrixXd jacobian = Eigen::MatrixXd::Zero(outputs, x.size());
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    if (!(sigma(i) > 0.0)) continue;
    const double step = 0.1 * sigma(i);
    Eigen::VectorXd plus = x, minus = x;
    plus(i) += step;
    minus(i) -= step;
    jacobian.col(i) = (f(plus) - f(minus)) / (2.0 * step);
  }
  return jacobian;
}

// The laser plane's and the scanned points' 1σ (ScannerCalibrationReport), from the camera's joint
// covariance and the plane fit's own. The plane is a function of the camera (the laser points are its rays
// cut with the block) plus the stripe noise: Σ_plane = J Σ_camera Jᵀ + Σ_fit, where Σ_fit = s² (AᵀA)⁻¹ of
// the point-to-plane least squares over the inliers (rows (u·(p−c), v·(p−c), 1), s² from its residuals),
// and the cross-covariance with the camera is J Σ_camera. A scanned point (eq. 12: the pixel's ray cut
// with the plane) then gets J_p Σ J_pᵀ over both. Numeric Jacobians: the triangulation and the plane fit
// are cheap, and their derivatives through the camera models' undistortion are not worth writing out.
void propagate_uncertainty(const CameraParameters& parameters, const CameraCovariance& camera_covariance,
                           const ScannerCalibrationOptions& options, const optics::ImageSize& image_size,
                           const std::vector<LaserView>& lasers, ScannerCalibrationReport& report) {
  const optics::LaserPlane& plane = report.laser.plane;
  // The inliers of the calibrated plane, kept fixed while the camera is varied.
  const CameraAndDirection calibrated = camera_from_parameters(parameters, options.model, image_size);
  const Eigen::Vector3d nominal_direction = calibrated.stage_direction;
  const LaserPoints nominal = laser_points(*calibrated.camera, nominal_direction, lasers);
  std::vector<std::size_t> inliers;
  for (std::size_t i = 0; i < nominal.points.size(); ++i) {
    if (std::abs(plane.signed_distance_mm(nominal.points[i])) <= report.laser.inlier_threshold_mm) inliers.push_back(i);
  }
  if (inliers.size() < 4) return;
  PlaneCoordinates coordinates;
  coordinates.n0 = plane.normal;
  coordinates.u = plane.normal.unitOrthogonal();
  coordinates.v = plane.normal.cross(coordinates.u);
  coordinates.c = Eigen::Vector3d::Zero();
  for (const std::size_t i : inliers) coordinates.c += nominal.points[i];
  coordinates.c /= static_cast<double>(inliers.size());
  report.laser_plane_centroid_mm = coordinates.c;

  // The camera part: the plane refitted (plain least squares over the same inliers, as the robust fit's
  // last step is) through each perturbed camera.
  const auto plane_of_camera = [&](const Eigen::VectorXd& x) -> Eigen::VectorXd {
    const auto [camera, direction] = camera_from_parameters(x, options.model, image_size);
    std::vector<Eigen::Vector3d> points;
    points.reserve(inliers.size());
    for (const std::size_t i : inliers) {
      const optics::Ray3 ray = camera->ray_from_pixel(nominal.pixels[i]);
      const double depth_mm = nominal.block_depths[i] / nominal_direction.z() * direction.z();
      points.push_back(ray.point_at((depth_mm - ray.origin_mm.z()) / ray.direction.z()));
    }
    PlaneFitOptions fit_options;
    fit_options.orientation = coordinates.n0;
    const PlaneFitReport fit = fit_plane(points, fit_options);
    return coordinates.of(optics::LaserPlane::from_coefficients(fit.plane.normal.x(), fit.plane.normal.y(),
                                                                fit.plane.normal.z(), fit.plane.offset_mm));
  };
  const Eigen::VectorXd camera_sigma = camera_covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
  const Eigen::MatrixXd plane_from_camera = numeric_jacobian(parameters, camera_sigma, 3, plane_of_camera);

  // The stripe-noise part.
  Eigen::Matrix3d normal_matrix = Eigen::Matrix3d::Zero();
  double residual_sum = 0.0;
  for (const std::size_t i : inliers) {
    const Eigen::Vector3d offset = nominal.points[i] - coordinates.c;
    const Eigen::Vector3d row(coordinates.u.dot(offset), coordinates.v.dot(offset), 1.0);
    normal_matrix += row * row.transpose();
    residual_sum += std::pow(plane.signed_distance_mm(nominal.points[i]), 2);
  }
  const double residual_variance = residual_sum / static_cast<double>(inliers.size() - 3);
  const Eigen::Matrix3d fit_covariance = residual_variance * normal_matrix.inverse();

  // The joint covariance of (camera, plane).
  constexpr int kJoint = kCameraParameterCount + 3;
  Eigen::MatrixXd joint = Eigen::MatrixXd::Zero(kJoint, kJoint);
  joint.topLeftCorner(kCameraParameterCount, kCameraParameterCount) = camera_covariance;
  const Eigen::MatrixXd cross = plane_from_camera * camera_covariance;  // 3 × 19
  joint.bottomLeftCorner(3, kCameraParameterCount) = cross;
  joint.topRightCorner(kCameraParameterCount, 3) = cross.transpose();
  joint.bottomRightCorner(3, 3) =
      plane_from_camera * camera_covariance * plane_from_camera.transpose() + fit_covariance;
  const Eigen::Matrix3d plane_covariance = joint.bottomRightCorner(3, 3);
  report.laser_plane_tilt_sigma_rad = std::sqrt(std::max(0.0, plane_covariance(0, 0) + plane_covariance(1, 1)));
  report.laser_plane_offset_sigma_mm = std::sqrt(std::max(0.0, plane_covariance(2, 2)));

  // Scanned points at the centre and the corners of the calibrated field.
  std::vector<const LaserView*> views;
  for (const auto& view : lasers) {
    if (!view.stripe_pixels.empty()) views.push_back(&view);
  }
  if (views.empty()) return;
  std::sort(views.begin(), views.end(),
            [](const LaserView* a, const LaserView* b) { return a->stage_position_mm < b->stage_position_mm; });
  const auto rows_sorted = [](const LaserView& view) {
    std::vector<Eigen::Vector2d> pixels = view.stripe_pixels;
    std::sort(pixels.begin(), pixels.end(), [](const auto& a, const auto& b) { return a.y() < b.y(); });
    return pixels;
  };
  const double middle_mm = 0.5 * (views.front()->stage_position_mm + views.back()->stage_position_mm);
  const LaserView* centre = *std::min_element(views.begin(), views.end(), [&](const LaserView* a, const LaserView* b) {
    return std::abs(a->stage_position_mm - middle_mm) < std::abs(b->stage_position_mm - middle_mm);
  });
  std::vector<std::pair<std::string, Eigen::Vector2d>> places;
  {
    const auto pixels = rows_sorted(*centre);
    places.emplace_back("centre", pixels[pixels.size() / 2]);
  }
  for (const LaserView* view : {views.front(), views.back()}) {
    const auto pixels = rows_sorted(*view);
    const std::string stage = "stage " + std::to_string(static_cast<int>(std::lround(view->stage_position_mm))) + " mm";
    places.emplace_back(stage + ", first row", pixels.front());
    places.emplace_back(stage + ", last row", pixels.back());
  }
  Eigen::VectorXd theta(kJoint);
  theta << parameters, coordinates.of(plane);
  const Eigen::VectorXd theta_sigma = joint.diagonal().cwiseMax(0.0).cwiseSqrt();
  for (const auto& [where, pixel] : places) {
    const auto point_of = [&, &pixel = pixel](const Eigen::VectorXd& t) -> Eigen::VectorXd {
      const auto [camera, direction] =
          camera_from_parameters(t.head<kCameraParameterCount>(), options.model, image_size);
      const auto point = optics::triangulate(*camera, coordinates.plane(t.tail<3>()), pixel);
      return point ? Eigen::VectorXd(*point) : Eigen::VectorXd(Eigen::Vector3d::Constant(std::nan("")));
    };
    const Eigen::VectorXd point = point_of(theta);
    if (!point.allFinite()) continue;
    const Eigen::MatrixXd point_jacobian = numeric_jacobian(theta, theta_sigma, 3, point_of);
    if (!point_jacobian.allFinite()) continue;
    const Eigen::Matrix3d point_covariance = point_jacobian * joint * point_jacobian.transpose();
    report.point_sigma.push_back({where, pixel, point.head<3>(), std::sqrt(std::max(0.0, point_covariance.trace()))});
  }
}

}  // namespace

ScannerCalibrationReport calibrate_scanner(const std::vector<TargetView>& targets_in,
                                           const std::vector<LaserView>& lasers, const optics::ImageSize& image_size,
                                           const ScannerCalibrationOptions& options) {
  options.Check();
  std::vector<TargetView> targets = targets_in;
  std::vector<double> stage_positions;
  int hole_count = 0;
  for (const auto& view : targets) {
    if (!std::isfinite(view.stage_position_mm))
      throw std::invalid_argument("scanner calibration: stage position not finite");
    if (std::find(stage_positions.begin(), stage_positions.end(), view.stage_position_mm) == stage_positions.end()) {
      stage_positions.push_back(view.stage_position_mm);
    }
    hole_count += static_cast<int>(view.holes.size());
  }
  if (stage_positions.size() < 2) {
    throw std::invalid_argument(
        "scanner calibration: target images at two or more stage positions are needed (better: five or more "
        "spanning the whole depth of field; a short span ruins the focal length)");
  }
  if (hole_count < 20) throw std::invalid_argument("scanner calibration: fewer than 20 hole observations");
  if (lasers.empty()) throw std::invalid_argument("scanner calibration: no laser images");

  ScannerCalibrationReport report;
  report.model = options.model;

  // 1. Normalised DLT, stage along the block's Z. det < 0: a left-handed target definition.
  const Eigen::Vector3d nominal_direction = Eigen::Vector3d::UnitZ();
  auto pairs = correspondences(targets, options.hole_pitch_mm, nominal_direction);
  optics::DltMatrix dlt = solve_normalised_dlt(pairs.points_mm, pairs.pixels);
  if (dlt.leftCols<3>().determinant() < 0.0) {
    if (!options.flip_left_handed_target) {
      throw std::invalid_argument(
          "scanner calibration: the target definition is left-handed (det R_w = -1, as in the paper's "
          "printed R_w): with X along the hole columns and Y along the rows, X x Y must point along the "
          "stage's positive travel. Reverse the row ids or the stage sign, or set flip_left_handed_target");
    }
    for (auto& view : targets) {
      for (auto& hole : view.holes) hole.row = -hole.row;
    }
    report.target_flipped = true;
    pairs = correspondences(targets, options.hole_pitch_mm, nominal_direction);
    dlt = solve_normalised_dlt(pairs.points_mm, pairs.pixels);
  }
  report.dlt_camera = std::make_unique<DltCameraModel>(DltCameraModel::from_dlt_matrix(dlt, {}, image_size));
  report.dlt_reprojection =
      reprojection_statistics(*report.dlt_camera, targets, options.hole_pitch_mm, nominal_direction);
  report.dlt_laser = fit_laser_plane(*report.dlt_camera, nominal_direction, lasers, options.laser_plane);

  // 2. Ceres refinement from the DLT (skew dropped: eq. 5 has none).
  const PinholeIntrinsics start = report.dlt_camera->intrinsics();
  double intrinsics[4] = {start.fx_px, start.fy_px, start.cx_px, start.cy_px};
  double distortion[5] = {0, 0, 0, 0, 0};
  Eigen::Quaterniond rotation(report.dlt_camera->camera_from_scanner().linear());
  Eigen::Vector3d translation = report.dlt_camera->camera_from_scanner().translation();
  Eigen::Vector3d stage_direction = nominal_direction;

  ceres::Problem problem;
  std::vector<ceres::ResidualBlockId> hole_blocks;
  ceres::ResidualBlockId prior_block = nullptr;
  ceres::LossFunction* loss = options.huber_px > 0.0 ? new ceres::HuberLoss(options.huber_px) : nullptr;
  for (const auto& view : targets) {
    for (const auto& hole : view.holes) {
      const Eigen::Vector2d hole_mm(hole.column * options.hole_pitch_mm, hole.row * options.hole_pitch_mm);
      ceres::CostFunction* cost =
          options.model == CameraModelKind::kDlt
              ? HoleReprojectionCost<CameraModelKind::kDlt>::Create(hole.pixel, hole_mm, view.stage_position_mm)
              : HoleReprojectionCost<CameraModelKind::kOpenCv>::Create(hole.pixel, hole_mm, view.stage_position_mm);
      // One loss object for all residuals (the problem deletes it once).
      hole_blocks.push_back(problem.AddResidualBlock(cost, loss, intrinsics, distortion, rotation.coeffs().data(),
                                                     translation.data(), stage_direction.data()));
    }
  }
  problem.SetManifold(rotation.coeffs().data(), new ceres::EigenQuaternionManifold());
  if (options.refine_stage_direction) {
    problem.SetManifold(stage_direction.data(), new ceres::SphereManifold<3>());
    if (options.stage_direction_prior_rad > 0.0) {
      prior_block = problem.AddResidualBlock(StageDirectionPrior::Create(options.stage_direction_prior_rad), nullptr,
                                             stage_direction.data());
    }
  } else {
    problem.SetParameterBlockConstant(stage_direction.data());
  }
  std::vector<int> fixed_distortion;
  const bool dlt_model = options.model == CameraModelKind::kDlt;
  if (!options.refine_k3) fixed_distortion.push_back(dlt_model ? 2 : 4);
  if (!options.refine_tangential) {
    fixed_distortion.push_back(dlt_model ? 3 : 2);
    fixed_distortion.push_back(dlt_model ? 4 : 3);
  }
  if (!fixed_distortion.empty()) problem.SetManifold(distortion, new ceres::SubsetManifold(5, fixed_distortion));

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = 1e-16;
  solver_options.gradient_tolerance = 1e-16;
  solver_options.parameter_tolerance = 1e-14;
  solver_options.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  report.iterations = static_cast<int>(summary.iterations.size());
  report.converged = summary.termination_type == ceres::CONVERGENCE;
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  report.solver_message = summary.message;
  if (!summary.IsSolutionUsable()) {
    throw std::runtime_error("scanner calibration: the refinement failed: " + summary.message);
  }

  // 1σ from the Jacobian at the solution (ceres::Covariance assumes unit-variance residuals), scaled by
  // the hole residuals' own variance s² = Σr² / redundancy. A stage-direction prior is already in units of
  // its σ: for the covariance it is re-added with σ / s, so that after the scaling by s² it keeps its own
  // weight. (With a Huber loss the scale is the robustified cost's: slightly low when residuals exceed
  // huber_px.)
  const std::optional<CameraCovariance> camera_covariance = estimate_uncertainty(
      problem, hole_blocks, prior_block, options,
      {intrinsics, distortion, rotation.coeffs().data(), translation.data(), stage_direction.data()}, report);
  CameraParameters parameters;
  parameters << intrinsics[0], intrinsics[1], intrinsics[2], intrinsics[3], distortion[0], distortion[1], distortion[2],
      distortion[3], distortion[4], rotation.coeffs(), translation, stage_direction;

  PinholeIntrinsics refined;
  refined.fx_px = intrinsics[0];
  refined.fy_px = intrinsics[1];
  refined.cx_px = intrinsics[2];
  refined.cy_px = intrinsics[3];
  Eigen::Isometry3d camera_from_scanner = Eigen::Isometry3d::Identity();
  camera_from_scanner.linear() = rotation.normalized().toRotationMatrix();
  camera_from_scanner.translation() = translation;
  report.camera = make_camera(options.model, refined, distortion, camera_from_scanner, image_size);
  report.stage_direction = stage_direction.normalized();
  report.reprojection = reprojection_statistics(*report.camera, targets, options.hole_pitch_mm, report.stage_direction);
  for (const auto& view : targets) {
    report.reprojection_per_view.push_back(
        reprojection_statistics(*report.camera, {view}, options.hole_pitch_mm, report.stage_direction));
  }

  // 3. The laser plane with the refined camera.
  report.laser = fit_laser_plane(*report.camera, report.stage_direction, lasers, options.laser_plane);
  if (camera_covariance) {
    propagate_uncertainty(parameters, *camera_covariance, options, image_size, lasers, report);
  }
  return report;
}

}  // namespace scancell::calib
