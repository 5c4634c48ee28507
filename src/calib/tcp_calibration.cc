#include "calib/tcp_calibration.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>

#include "calib/circle_fit.h"
#include "calib/sphere_fit.h"
#include "calib/tcp_point_solver.h"
#include "geometry/abb_pose.h"

namespace scancell::calib {

namespace {

using geometry::Matrix3;
using geometry::Quaternion;
using Matrix6 = Eigen::Matrix<double, 6, 6>;
using Vector6 = Eigen::Matrix<double, 6, 1>;

// The paper's eq. (14) residual, |M·X·p − c|² − r², with X's rotation in ABB Euler ZYX angles.
struct PaperAlgebraicSphereCost {
  PaperAlgebraicSphereCost(const Eigen::Matrix4d& base_from_flange, const Vector3& point_mm, double radius_mm)
      : base_from_flange_(base_from_flange), point_(point_mm), radius_(radius_mm) {}

  template <typename T>
  bool operator()(const T* euler_zyx, const T* t, const T* c, T* residual) const {
    // R = Rz(a)·Ry(b)·Rx(g).
    const T ca = cos(euler_zyx[0]), sa = sin(euler_zyx[0]);
    const T cb = cos(euler_zyx[1]), sb = sin(euler_zyx[1]);
    const T cg = cos(euler_zyx[2]), sg = sin(euler_zyx[2]);
    const T r[9] = {ca * cb,
                    ca * sb * sg - sa * cg,
                    ca * sb * cg + sa * sg,
                    sa * cb,
                    sa * sb * sg + ca * cg,
                    sa * sb * cg - ca * sg,
                    -sb,
                    cb * sg,
                    cb * cg};
    T flange[3];
    for (int row = 0; row < 3; ++row) {
      flange[row] =
          r[3 * row] * T(point_.x()) + r[3 * row + 1] * T(point_.y()) + r[3 * row + 2] * T(point_.z()) + t[row];
    }
    T squared = T(0.0);
    for (int row = 0; row < 3; ++row) {
      const T base = T(base_from_flange_(row, 0)) * flange[0] + T(base_from_flange_(row, 1)) * flange[1] +
                     T(base_from_flange_(row, 2)) * flange[2] + T(base_from_flange_(row, 3)) - c[row];
      squared += base * base;
    }
    residual[0] = squared - T(radius_ * radius_);
    return true;
  }

  static ceres::CostFunction* Create(const Isometry3& base_from_flange, const Vector3& point_mm, double radius_mm) {
    return new ceres::AutoDiffCostFunction<PaperAlgebraicSphereCost, 1, 3, 3, 3>(
        new PaperAlgebraicSphereCost(base_from_flange.matrix(), point_mm, radius_mm));
  }

 private:
  Eigen::Matrix4d base_from_flange_;
  Vector3 point_;
  double radius_;
};

// Centre-level residual of the initial value: R_i·(R·s_i + t) + t_i − c, s_i the sphere centre one profile
// gives in the scanner frame.
struct SphereCentreConsistencyCost {
  SphereCentreConsistencyCost(const Isometry3& base_from_flange, const Vector3& centre_scanner_mm)
      : base_from_flange_(base_from_flange.matrix()), centre_(centre_scanner_mm) {}
  template <typename T>
  bool operator()(const T* q, const T* t, const T* c, T* residual) const {
    // q in Eigen's x,y,z,w order; ceres::QuaternionRotatePoint wants w,x,y,z.
    const T q_wxyz[4] = {q[3], q[0], q[1], q[2]};
    const T s[3] = {T(centre_.x()), T(centre_.y()), T(centre_.z())};
    T rotated[3];
    ceres::UnitQuaternionRotatePoint(q_wxyz, s, rotated);
    const T flange[3] = {rotated[0] + t[0], rotated[1] + t[1], rotated[2] + t[2]};
    for (int row = 0; row < 3; ++row) {
      residual[row] = T(base_from_flange_(row, 0)) * flange[0] + T(base_from_flange_(row, 1)) * flange[1] +
                      T(base_from_flange_(row, 2)) * flange[2] + T(base_from_flange_(row, 3)) - c[row];
    }
    return true;
  }
  static ceres::CostFunction* Create(const Isometry3& base_from_flange, const Vector3& centre_scanner_mm) {
    return new ceres::AutoDiffCostFunction<SphereCentreConsistencyCost, 3, 4, 3, 3>(
        new SphereCentreConsistencyCost(base_from_flange, centre_scanner_mm));
  }

 private:
  Eigen::Matrix4d base_from_flange_;
  Vector3 centre_;
};

ceres::Solver::Options solver_options_for(int max_iterations) {
  ceres::Solver::Options options;
  options.max_num_iterations = max_iterations;
  options.linear_solver_type = ceres::DENSE_QR;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  options.function_tolerance = 1e-12;
  options.gradient_tolerance = 1e-14;
  options.parameter_tolerance = 1e-12;
  return options;
}

std::vector<TcpObservation> usable_observations(const std::vector<TcpObservation>& observations,
                                                const ObservabilityOptions& options) {
  std::vector<TcpObservation> usable;
  for (const auto& observation : observations) {
    if (observation.points_scanner_mm.size() >= options.min_points_per_observation) usable.push_back(observation);
  }
  return usable;
}

void check_observations(const std::vector<TcpObservation>& observations) {
  if (observations.empty()) throw std::invalid_argument("TCP calibration: no observations");
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const auto& pose = observations[i].base_from_flange;
    if (!pose.matrix().allFinite() || !geometry::is_proper_rotation(pose.linear(), 1e-6)) {
      throw std::invalid_argument("TCP calibration: observation " + std::to_string(i) +
                                  " has a flange pose that is not a finite proper rigid transform");
    }
    check_finite_points(observations[i].points_scanner_mm, "TCP calibration: observation " + std::to_string(i));
  }
}

Quaternion random_rotation(std::mt19937_64& rng) {
  // Shoemake's uniform sampling of unit quaternions.
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const double u1 = uniform(rng), u2 = uniform(rng), u3 = uniform(rng);
  const double a = std::sqrt(1.0 - u1), b = std::sqrt(u1);
  return Quaternion(b * std::cos(2.0 * geometry::kPi * u3), a * std::sin(2.0 * geometry::kPi * u2),
                    a * std::cos(2.0 * geometry::kPi * u2), b * std::sin(2.0 * geometry::kPi * u3));
}

// One profile's circle: the sphere centre lies at centre ± half_height·normal (scanner frame).
struct ProfileCircle {
  Isometry3 base_from_flange;
  Vector3 center_mm;
  Vector3 normal;
  double half_height_mm;  // √(r² − ρ²)
};

// Linear solve of R_i·(R·(q_i + s_i·n_i) + t) + t_i = c for (t, c), with the unknown s_i projected out:
// each pose constrains (t, c) across the line direction v_i = R_i·R·n_i. Returns the cost, x = (t, c).
double solve_translation_and_centre(const std::vector<ProfileCircle>& circles, const Matrix3& rotation, Vector6* x) {
  Matrix6 normal_matrix = Matrix6::Zero();
  Vector6 rhs = Vector6::Zero();
  double bb = 0.0;
  for (const auto& circle : circles) {
    const Matrix3& flange_rotation = circle.base_from_flange.linear();
    const Vector3 v = flange_rotation * (rotation * circle.normal);
    const Matrix3 projector = Matrix3::Identity() - v * v.transpose();
    const Vector3 b = -circle.base_from_flange.translation() - flange_rotation * (rotation * circle.center_mm);
    const Matrix3 rt_p = flange_rotation.transpose() * projector;
    normal_matrix.block<3, 3>(0, 0) += rt_p * flange_rotation;
    normal_matrix.block<3, 3>(0, 3) -= rt_p;
    normal_matrix.block<3, 3>(3, 0) -= projector * flange_rotation;
    normal_matrix.block<3, 3>(3, 3) += projector;
    const Vector3 pb = projector * b;
    rhs.head<3>() += flange_rotation.transpose() * pb;
    rhs.tail<3>() -= pb;
    bb += b.dot(pb);
  }
  // The component of t along X's laser-plane normal is not seen here (it trades with every s_i): a tiny
  // ridge picks the minimum-norm solution; the side resolution below fixes it.
  const double ridge = 1e-9 * std::max(normal_matrix.trace(), 1.0);
  *x = (normal_matrix + ridge * Matrix6::Identity()).ldlt().solve(rhs);
  return std::max(0.0, bb - 2.0 * x->dot(rhs) + x->dot(normal_matrix * *x));
}

}  // namespace

const char* to_string(TcpStatus status) {
  switch (status) {
    case TcpStatus::kOk:
      return "ok";
    case TcpStatus::kTooFewObservations:
      return "too few observations";
    case TcpStatus::kPureTranslation:
      return "pure translation";
    case TcpStatus::kInsufficientRotation:
      return "insufficient rotation";
    case TcpStatus::kIllConditioned:
      return "ill-conditioned";
    case TcpStatus::kNoInitialValue:
      return "no initial value";
    case TcpStatus::kSolverFailed:
      return "solver failed";
    case TcpStatus::kResidualTooLarge:
      return "residual too large";
  }
  return "unknown";
}

void ObservabilityOptions::Check() const {
  if (min_observations < 3) throw std::invalid_argument("observability: min_observations must be >= 3");
  if (min_points_per_observation < 3)
    throw std::invalid_argument("observability: min_points_per_observation must be >= 3");
  if (!(min_rotation_spread_deg >= 0.0) || !(min_off_axis_rotation_deg >= 0.0)) {
    throw std::invalid_argument("observability: rotation limits must be >= 0");
  }
  if (!(max_condition_number > 1.0)) throw std::invalid_argument("observability: max_condition_number must be > 1");
}

void TcpCalibrationOptions::Check() const {
  if (!(std::isfinite(sphere_radius_mm) && sphere_radius_mm > 0.0)) {
    throw std::invalid_argument("TCP calibration: sphere_radius_mm must be a positive number");
  }
  if (!(radius_prior_sigma_mm >= 0.0)) {
    throw std::invalid_argument("TCP calibration: radius_prior_sigma_mm must be >= 0 (0: the radius free)");
  }
  if (!estimate_radius && radius_prior_sigma_mm == 0.0) {
    throw std::invalid_argument("TCP calibration: radius_prior_sigma_mm 0 (free) needs estimate_radius");
  }
  if (max_noise_iterations < 0) throw std::invalid_argument("TCP calibration: max_noise_iterations must be >= 0");
  if (!(max_residual_noise_ratio >= 0.0)) {
    throw std::invalid_argument("TCP calibration: max_residual_noise_ratio must be >= 0 (0: no check)");
  }
  if (!(sensor_sigma_mm > 0.0)) throw std::invalid_argument("TCP calibration: sensor_sigma_mm must be > 0");
  if (!(robot_translation_sigma_mm > 0.0)) {
    throw std::invalid_argument("TCP calibration: robot_translation_sigma_mm must be > 0");
  }
  if (!(huber_threshold_sigmas >= 0.0))
    throw std::invalid_argument("TCP calibration: huber_threshold_sigmas must be >= 0");
  if (coarse_rotation_samples < 1) throw std::invalid_argument("TCP calibration: coarse_rotation_samples must be >= 1");
  if (!(weak_translation_prior_sigma_mm > 0.0)) {
    throw std::invalid_argument("TCP calibration: weak_translation_prior_sigma_mm must be > 0");
  }
  if (max_iterations < 1) throw std::invalid_argument("TCP calibration: max_iterations must be >= 1");
  if (initial_flange_from_scanner && !geometry::is_proper_rotation(initial_flange_from_scanner->linear(), 1e-6)) {
    throw std::invalid_argument("TCP calibration: initial_flange_from_scanner is not a proper rigid transform");
  }
  observability.Check();
}

ObservabilityReport assess_pose_rotations(const std::vector<TcpObservation>& observations,
                                          const ObservabilityOptions& options) {
  options.Check();
  ObservabilityReport report;
  std::vector<const TcpObservation*> usable;  // pointers: the point lists can hold a million points
  for (const auto& observation : observations) {
    if (observation.points_scanner_mm.size() >= options.min_points_per_observation) usable.push_back(&observation);
  }
  report.num_usable_observations = usable.size();
  if (usable.size() < options.min_observations) {
    report.status = TcpStatus::kTooFewObservations;
    report.message = std::to_string(usable.size()) +
                     " usable poses (with >= " + std::to_string(options.min_points_per_observation) +
                     " points), need " + std::to_string(options.min_observations);
    return report;
  }
  // Rotation vectors of every pose relative to the first, in the base frame: for rotation about one axis
  // only they are all parallel to it.
  const Matrix3 first = usable.front()->base_from_flange.linear();
  Eigen::MatrixXd vectors(usable.size(), 3);
  for (std::size_t i = 0; i < usable.size(); ++i) {
    const Eigen::AngleAxisd relative(Matrix3(usable[i]->base_from_flange.linear() * first.transpose()));
    vectors.row(static_cast<Eigen::Index>(i)) = (relative.angle() * relative.axis()).transpose();
    report.rotation_spread_deg = std::max(report.rotation_spread_deg, geometry::degrees_from_radians(relative.angle()));
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(vectors);
  const Eigen::Vector3d singular = svd.singularValues();
  report.off_axis_rotation_deg = geometry::degrees_from_radians(
      std::sqrt((singular(1) * singular(1) + singular(2) * singular(2)) / static_cast<double>(usable.size())));
  if (report.rotation_spread_deg < options.min_rotation_spread_deg) {
    report.status = TcpStatus::kPureTranslation;
    report.message = "the flange rotates by at most " + std::to_string(report.rotation_spread_deg) +
                     " deg: X's translation and the sphere centre cannot be told apart";
  } else if (report.off_axis_rotation_deg < options.min_off_axis_rotation_deg) {
    report.status = TcpStatus::kInsufficientRotation;
    report.message = "the flange rotates about one axis only (" + std::to_string(report.off_axis_rotation_deg) +
                     " deg RMS off it): X's translation along that axis is not observable";
  }
  return report;
}

ObservabilityReport assess_tcp_observability(const std::vector<TcpObservation>& observations,
                                             const Isometry3& flange_from_scanner, const Vector3& sphere_center_base_mm,
                                             double sphere_radius_mm, const ObservabilityOptions& options) {
  ObservabilityReport report = assess_pose_rotations(observations, options);
  if (!report.ok()) return report;
  (void)sphere_radius_mm;  // the Jacobian's rows do not depend on r (it only enters the residual's value)
  // J^T J of the point residuals with respect to (ω, t, c), columns scaled to unit norm.
  Eigen::Matrix<double, 9, 9> information = Eigen::Matrix<double, 9, 9>::Zero();
  std::size_t num_points = 0;
  for (const auto& observation : observations) {
    if (observation.points_scanner_mm.size() < options.min_points_per_observation) continue;
    const Matrix3& flange_rotation = observation.base_from_flange.linear();
    for (const auto& p : observation.points_scanner_mm) {
      const Vector3 rotated = flange_from_scanner.linear() * p;
      const Vector3 d = observation.base_from_flange * (flange_from_scanner * p) - sphere_center_base_mm;
      const Vector3 u = d.normalized();
      const Vector3 u_flange = flange_rotation.transpose() * u;
      Eigen::Matrix<double, 9, 1> row;
      row << rotated.cross(u_flange), u_flange, -u;
      information += row * row.transpose();
      ++num_points;
    }
  }
  const Eigen::Matrix<double, 9, 1> scale = information.diagonal().cwiseMax(1e-300).cwiseSqrt().cwiseInverse();
  const Eigen::Matrix<double, 9, 9> scaled = scale.asDiagonal() * information * scale.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> eigen(scaled);
  const double smallest = std::max(eigen.eigenvalues()(0), 0.0);
  const double largest = eigen.eigenvalues()(8);
  report.smallest_singular_value = std::sqrt(smallest / static_cast<double>(std::max<std::size_t>(num_points, 1)));
  report.condition_number = smallest > 0.0 ? std::sqrt(largest / smallest) : std::numeric_limits<double>::infinity();
  if (!(report.condition_number <= options.max_condition_number)) {
    report.status = TcpStatus::kIllConditioned;
    report.message = "condition number of the scaled Jacobian " + std::to_string(report.condition_number) +
                     " exceeds " + std::to_string(options.max_condition_number) +
                     ": the pose set does not determine X (more rotation, offsets on both sides of the centre)";
  }
  return report;
}

std::optional<TcpInitialValue> find_initial_flange_from_scanner(const std::vector<TcpObservation>& observations,
                                                                const TcpCalibrationOptions& options) {
  options.Check();
  const double radius = options.sphere_radius_mm;
  // 1. One circle per profile; a few hundred points are plenty for an initial value.
  std::vector<ProfileCircle> circles;
  constexpr std::size_t kMaxPointsPerCircle = 300;
  CircleFitOptions circle_options;
  for (const auto& observation : observations) {
    const auto& points = observation.points_scanner_mm;
    if (points.size() < options.observability.min_points_per_observation) continue;
    std::vector<Vector3> subset;
    const std::size_t stride = (points.size() + kMaxPointsPerCircle - 1) / kMaxPointsPerCircle;
    for (std::size_t k = 0; k < points.size(); k += stride) subset.push_back(points[k]);
    try {
      const Circle3d circle = fit_circle_3d(subset, circle_options);
      if (!(circle.radius_mm > 0.0) || circle.radius_mm > 1.5 * radius) continue;
      const auto candidates = sphere_centers_from_profile_circle(circle, radius);
      ProfileCircle profile{observation.base_from_flange, circle.center_mm, circle.normal,
                            (candidates[0] - circle.center_mm).norm()};
      circles.push_back(profile);
    } catch (const std::invalid_argument&) {
      continue;  // a collinear or tiny profile gives no circle; the pose still counts in the final solve
    }
  }
  if (circles.size() < 3) return std::nullopt;
  // All profiles lie in the one laser plane: give their normals one sign.
  for (auto& circle : circles) {
    if (circle.normal.dot(circles.front().normal) < 0.0) circle.normal = -circle.normal;
  }

  // 2. Coarse search over SO(3): seeded random rotations, each with the linear solve for (t, c).
  struct Candidate {
    double cost;
    Quaternion rotation;
  };
  std::vector<Candidate> best;
  constexpr std::size_t kCandidates = 4;
  std::mt19937_64 rng(options.coarse_search_seed);
  Vector6 x;
  for (int k = 0; k < options.coarse_rotation_samples; ++k) {
    const Quaternion rotation = random_rotation(rng);
    const double cost = solve_translation_and_centre(circles, rotation.toRotationMatrix(), &x);
    if (best.size() < kCandidates || cost < best.back().cost) {
      best.push_back({cost, rotation});
      std::sort(best.begin(), best.end(), [](const Candidate& a, const Candidate& b) { return a.cost < b.cost; });
      if (best.size() > kCandidates) best.pop_back();
    }
  }

  // 3. For each candidate: resolve which side of the laser plane the centre lies on, refine on the centres.
  std::optional<TcpInitialValue> result;
  double result_cost = std::numeric_limits<double>::infinity();
  for (const auto& candidate : best) {
    const Matrix3 rotation = candidate.rotation.toRotationMatrix();
    solve_translation_and_centre(circles, rotation, &x);
    Vector3 t = x.head<3>();
    const Vector3 c = x.tail<3>();
    // s_i, the signed offset of the centre along n_i, up to the common shift α of the unseen direction.
    std::vector<double> offsets;
    for (const auto& circle : circles) {
      const Matrix3& flange_rotation = circle.base_from_flange.linear();
      const Vector3 v = flange_rotation * (rotation * circle.normal);
      offsets.push_back(
          v.dot(c - circle.base_from_flange.translation() - flange_rotation * (rotation * circle.center_mm + t)));
    }
    // α so that |s_i + α| best matches the half heights √(r² − ρ_i²): the candidates are the exact matches.
    double best_alpha = 0.0, best_alpha_cost = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < circles.size(); ++j) {
      for (const double alpha : {circles[j].half_height_mm - offsets[j], -circles[j].half_height_mm - offsets[j]}) {
        double cost = 0.0;
        for (std::size_t i = 0; i < circles.size(); ++i) {
          const double e = std::abs(offsets[i] + alpha) - circles[i].half_height_mm;
          cost += e * e;
        }
        if (cost < best_alpha_cost) {
          best_alpha_cost = cost;
          best_alpha = alpha;
        }
      }
    }
    // The shift moves t along X's laser-plane normal: t − α·R·n.
    t -= best_alpha * (rotation * circles.front().normal);
    double q[4] = {candidate.rotation.x(), candidate.rotation.y(), candidate.rotation.z(), candidate.rotation.w()};
    double translation[3] = {t.x(), t.y(), t.z()};
    double centre[3] = {c.x(), c.y(), c.z()};
    ceres::Problem problem;
    for (std::size_t i = 0; i < circles.size(); ++i) {
      const double side = offsets[i] + best_alpha >= 0.0 ? 1.0 : -1.0;
      const Vector3 sphere_centre = circles[i].center_mm + side * circles[i].half_height_mm * circles[i].normal;
      problem.AddResidualBlock(SphereCentreConsistencyCost::Create(circles[i].base_from_flange, sphere_centre),
                               new ceres::HuberLoss(1.0), q, translation, centre);
    }
    problem.SetManifold(q, new ceres::EigenQuaternionManifold());
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options_for(50), &problem, &summary);
    if (!summary.IsSolutionUsable() || summary.final_cost >= result_cost) continue;
    result_cost = summary.final_cost;
    TcpInitialValue value;
    value.flange_from_scanner = geometry::make_isometry(Quaternion(q[3], q[0], q[1], q[2]),
                                                        Vector3(translation[0], translation[1], translation[2]));
    value.sphere_center_base_mm = Vector3(centre[0], centre[1], centre[2]);
    result = value;
  }
  return result;
}

namespace {

// The noise floor of the estimates (mm): no scanner or robot is better than 0.1 µm, and a σ of exactly 0
// (noise-free simulated data) would make the weights infinite.
constexpr double kNoiseFloorMm = 1e-4;

int parameter_count(const TcpPointProblem& problem) { return problem.estimate_radius ? 10 : 9; }

// Information and gradient of the priors on the global parameters [ω, t, c, r] at the state.
void add_priors(const TcpPointProblem& problem, const TcpPointState& state, Eigen::MatrixXd* information,
                Eigen::VectorXd* gradient) {
  const double translation_information =
      1.0 / (problem.translation_prior_sigma_mm * problem.translation_prior_sigma_mm);
  information->block<3, 3>(3, 3) += translation_information * Matrix3::Identity();
  gradient->segment<3>(3) += translation_information * (state.translation_mm - problem.translation_prior_mean_mm);
  if (problem.estimate_radius && problem.radius_prior_sigma_mm > 0.0) {
    const double radius_information = 1.0 / (problem.radius_prior_sigma_mm * problem.radius_prior_sigma_mm);
    (*information)(9, 9) += radius_information;
    (*gradient)(9) += radius_information * (state.radius_mm - problem.radius_prior_mean_mm);
  }
}

// The M-estimator's equations at the state with the per-pose corrections τ_i profiled out for a prior
// precision `tau_information` (1/mm², may differ from the problem's: the noise estimate tries others), all
// from the linearisation at the state (exact for a linear model): the profiled information S (priors in),
// the profiled score per pose, the joint posterior covariance of each τ_i (X's uncertainty included) and
// the pieces of the restricted log-likelihood of tau_information.
struct ProfiledEquations {
  Eigen::MatrixXd information;
  std::vector<Eigen::VectorXd> pose_scores;
  std::vector<Matrix3> tau_covariances;
  double restricted_log_likelihood = 0.0;
};

ProfiledEquations profile_equations(const std::vector<PoseNormalEquations>& blocks, const TcpPointProblem& problem,
                                    const TcpPointState& state, double tau_information) {
  const int n = parameter_count(problem);
  ProfiledEquations out;
  out.information = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd score = Eigen::VectorXd::Zero(n);
  Eigen::MatrixXd prior_information = Eigen::MatrixXd::Zero(10, 10);
  Eigen::VectorXd prior_gradient = Eigen::VectorXd::Zero(10);
  add_priors(problem, state, &prior_information, &prior_gradient);
  out.information += prior_information.topLeftCorner(n, n);
  score += prior_gradient.head(n);
  double quadratic = 0.0, log_det_tau = 0.0;
  std::vector<Eigen::MatrixXd> couplings(blocks.size());
  std::vector<Matrix3> inverses(blocks.size());
  std::vector<Vector3> tau_scores(blocks.size());
  for (std::size_t i = 0; i < blocks.size(); ++i) {
    const Eigen::MatrixXd a_t_a = blocks[i].a_t_a.topLeftCorner(n, n);
    Eigen::VectorXd pose_score = blocks[i].a_t_r.head(n);
    if (problem.model_pose_error) {
      couplings[i] = blocks[i].a_t_b.topRows(n);
      const Matrix3 d = blocks[i].b_t_b + tau_information * Matrix3::Identity();
      inverses[i] = d.inverse();
      tau_scores[i] = blocks[i].b_t_r + tau_information * state.corrections_mm[i];
      out.information += a_t_a - couplings[i] * inverses[i] * couplings[i].transpose();
      pose_score -= couplings[i] * inverses[i] * tau_scores[i];
      quadratic += 0.5 * tau_information * state.corrections_mm[i].squaredNorm() -
                   0.5 * tau_scores[i].dot(inverses[i] * tau_scores[i]);
      log_det_tau += std::log(d.determinant());
    } else {
      out.information += a_t_a;
    }
    score += pose_score;
    out.pose_scores.push_back(std::move(pose_score));
  }
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(out.information);
  const Eigen::MatrixXd covariance = ldlt.solve(Eigen::MatrixXd::Identity(n, n));
  if (problem.model_pose_error) {
    for (std::size_t i = 0; i < blocks.size(); ++i) {
      const Eigen::MatrixXd spill = inverses[i] * couplings[i].transpose();  // 3×n
      out.tau_covariances.push_back(inverses[i] + spill * covariance * spill.transpose());
    }
  }
  // Laplace approximation of the likelihood with the τ_i and X integrated out (X with a flat prior: REML):
  // −min cost − ½ log|H| + (3G/2) log(precision of the τ prior), H's log-determinant split by the Schur complement.
  const double minimum = quadratic - 0.5 * score.dot(ldlt.solve(score));
  const double log_det_information = ldlt.vectorD().array().abs().log().sum();
  out.restricted_log_likelihood = -minimum - 0.5 * log_det_tau - 0.5 * log_det_information +
                                  1.5 * static_cast<double>(blocks.size()) * std::log(tau_information);
  return out;
}

std::vector<PoseNormalEquations> estimating_blocks(const std::vector<TcpObservation>& observations,
                                                   const TcpPointProblem& problem, const TcpPointState& state) {
  std::vector<PoseNormalEquations> blocks;
  blocks.reserve(observations.size());
  for (std::size_t i = 0; i < observations.size(); ++i) {
    blocks.push_back(pose_estimating_equations(observations[i], state, state.corrections_mm[i], problem.sensor_sigma_mm,
                                               problem.huber_threshold));
    if (!problem.estimate_radius) blocks.back().a_t_b.row(9).setZero();
  }
  return blocks;
}

// The point residuals with the per-pose corrections, in mm.
std::vector<double> corrected_residuals_mm(const std::vector<TcpObservation>& observations,
                                           const TcpPointState& state) {
  std::vector<double> residuals;
  const Isometry3 x = geometry::make_isometry(state.rotation, state.translation_mm);
  for (std::size_t i = 0; i < observations.size(); ++i) {
    for (const auto& p : observations[i].points_scanner_mm) {
      residuals.push_back(
          (observations[i].base_from_flange * (x * p) + state.corrections_mm[i] - state.center_mm).norm() -
          state.radius_mm);
    }
  }
  return residuals;
}

// One update of the two variance components at the current optimum:
//  - σ_sensor from the scatter within each pose: the robust σ (MAD, unmoved by outliers) of the residuals
//    with the per-pose corrections, scaled by √(N / (N − p_eff)) for the parameters the fit spent on them
//    (X, the centre and the effective number of τ components, 3 − tr(V_τ)/σ_robot² each);
//  - σ_robot from the per-pose shifts: the maximum of the restricted likelihood over the τ prior's σ
//    (a search on log σ), X and the τ_i integrated out, from the linearisation at the optimum.
struct NoiseEstimate {
  double sensor_sigma_mm;
  double robot_translation_sigma_mm;
};

NoiseEstimate estimate_noise_components(const std::vector<TcpObservation>& observations, const TcpPointProblem& problem,
                                        const TcpPointState& state) {
  NoiseEstimate estimate{problem.sensor_sigma_mm, problem.robot_translation_sigma_mm};
  const std::vector<double> residuals = corrected_residuals_mm(observations, state);
  const double points = static_cast<double>(residuals.size());
  const double tau_information = 1.0 / (problem.robot_translation_sigma_mm * problem.robot_translation_sigma_mm);
  const auto current = estimating_blocks(observations, problem, state);
  const ProfiledEquations profiled = profile_equations(current, problem, state, tau_information);
  double spent = static_cast<double>(parameter_count(problem));
  for (const auto& covariance : profiled.tau_covariances) spent += 3.0 - tau_information * covariance.trace();
  estimate.sensor_sigma_mm =
      std::max(kNoiseFloorMm, robust_sigma(residuals) * std::sqrt(points / std::max(points - spent, 1.0)));
  if (!problem.model_pose_error) return estimate;

  // σ_robot with the new σ_sensor: the residuals renormalised, the same linearisation point.
  TcpPointProblem renormalised = problem;
  renormalised.sensor_sigma_mm = estimate.sensor_sigma_mm;
  const auto blocks = estimating_blocks(observations, renormalised, state);
  const auto log_likelihood = [&](double log_sigma) {
    return profile_equations(blocks, renormalised, state, std::exp(-2.0 * log_sigma)).restricted_log_likelihood;
  };
  // On a grid over 0.1 µm … 100 mm (10 steps a decade), climb from the current σ to the nearest maximum,
  // then golden-section search around it. The nearest, not the highest: far from the current σ the
  // linearisation fails (with a free radius the τ_i and the radius trade off, and the linear model then
  // promises a cost drop the real problem does not have); the outer loop re-linearises and climbs again.
  const double low = std::log(kNoiseFloorMm), high = std::log(100.0);
  constexpr int kGrid = 61;
  const auto grid = [&](int k) { return low + (high - low) * k / (kGrid - 1); };
  int best = std::clamp(
      static_cast<int>(std::lround((std::log(problem.robot_translation_sigma_mm) - low) / (high - low) * (kGrid - 1))),
      0, kGrid - 1);
  double best_value = log_likelihood(grid(best));
  for (const int direction : {1, -1}) {
    bool moved = false;
    while (best + direction >= 0 && best + direction < kGrid) {
      const double value = log_likelihood(grid(best + direction));
      if (!(value > best_value)) break;
      best += direction;
      best_value = value;
      moved = true;
    }
    if (moved) break;
  }
  double a = grid(std::max(best - 1, 0));
  double b = grid(std::min(best + 1, kGrid - 1));
  const double ratio = (std::sqrt(5.0) - 1.0) / 2.0;
  double x1 = b - ratio * (b - a), x2 = a + ratio * (b - a);
  double f1 = log_likelihood(x1), f2 = log_likelihood(x2);
  for (int iteration = 0; iteration < 40 && b - a > 1e-4; ++iteration) {
    if (f1 > f2) {
      b = x2;
      x2 = x1;
      f2 = f1;
      x1 = b - ratio * (b - a);
      f1 = log_likelihood(x1);
    } else {
      a = x1;
      x1 = x2;
      f1 = f2;
      x2 = a + ratio * (b - a);
      f2 = log_likelihood(x2);
    }
  }
  estimate.robot_translation_sigma_mm = std::max(kNoiseFloorMm, std::exp(0.5 * (a + b)));
  return estimate;
}

// Fills the report's covariances: the pose-clustered sandwich S⁻¹·(Σ_i g_i g_iᵀ)·S⁻¹ of the estimator that
// produced the result, with Huber's ψ in the scores g_i and ψ' in S (the per-pose corrections τ_i profiled
// out of both by their Schur complement), and the naive σ̂²·(JᵀJ)⁻¹ of a fit that treats every point as
// independent. Plain residuals at the Huber optimum would not have zero scores and inflate the meat.
void compute_covariances(const std::vector<TcpObservation>& observations, const TcpPointState& state,
                         const TcpPointProblem& problem, TcpCalibrationReport* report) {
  const int n = parameter_count(problem);
  const double tau_information = 1.0 / (problem.robot_translation_sigma_mm * problem.robot_translation_sigma_mm);
  const ProfiledEquations profiled =
      profile_equations(estimating_blocks(observations, problem, state), problem, state, tau_information);
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(n, n);
  for (const auto& score : profiled.pose_scores) meat += score * score.transpose();
  Eigen::MatrixXd plain = Eigen::MatrixXd::Zero(n, n);
  double sum_squares = 0.0;
  std::size_t num_points = 0;
  for (const auto& observation : observations) {
    // The naive covariance's residual leaves the per-pose correction out, as a per-point fit would.
    const PoseNormalEquations without =
        pose_estimating_equations(observation, state, Vector3::Zero(), problem.sensor_sigma_mm, 0.0);
    plain += without.a_t_a.topLeftCorner(n, n);
    sum_squares += 2.0 * without.half_squared_norm;
    num_points += observation.points_scanner_mm.size();
  }
  const double clusters = static_cast<double>(observations.size());
  // The usual small-sample factor of cluster-robust covariances, G/(G − 1).
  const double correction = clusters / std::max(clusters - 1.0, 1.0);
  const Eigen::MatrixXd bread = profiled.information.ldlt().solve(Eigen::MatrixXd::Identity(n, n));
  const Eigen::MatrixXd sandwich = correction * bread * meat * bread;
  const double variance = sum_squares / std::max(static_cast<double>(num_points) - n, 1.0);
  const Eigen::MatrixXd naive = variance * plain.ldlt().solve(Eigen::MatrixXd::Identity(n, n));
  report->covariance = sandwich.topLeftCorner<6, 6>();
  report->naive_covariance = naive.topLeftCorner<6, 6>();
  report->rotation_sigma_deg =
      geometry::degrees_from_radians(std::sqrt(report->covariance.topLeftCorner<3, 3>().trace()));
  report->translation_sigma_mm = std::sqrt(report->covariance.bottomRightCorner<3, 3>().trace());
  report->radius_sigma_mm = problem.estimate_radius ? std::sqrt(std::max(sandwich(9, 9), 0.0)) : 0.0;
}

std::vector<double> point_residuals(const std::vector<TcpObservation>& observations,
                                    const Isometry3& flange_from_scanner, const Vector3& centre, double radius) {
  std::vector<double> residuals;
  for (const auto& observation : observations) {
    const Isometry3 base_from_scanner = observation.base_from_flange * flange_from_scanner;
    for (const auto& p : observation.points_scanner_mm)
      residuals.push_back((base_from_scanner * p - centre).norm() - radius);
  }
  return residuals;
}

double rms_point_residual(const std::vector<TcpObservation>& observations, const Isometry3& flange_from_scanner,
                          const Vector3& centre, double radius, std::size_t* num_points) {
  double sum = 0.0;
  std::size_t count = 0;
  for (const auto& observation : observations) {
    const Isometry3 base_from_scanner = observation.base_from_flange * flange_from_scanner;
    for (const auto& p : observation.points_scanner_mm) {
      const double r = (base_from_scanner * p - centre).norm() - radius;
      sum += r * r;
      ++count;
    }
  }
  *num_points = count;
  return count ? std::sqrt(sum / static_cast<double>(count)) : 0.0;
}

// Shared front half of both solvers: validation, the pose-set checks and the initial value. Returns false
// (with the report filled in) when the pose set is refused.
bool prepare(const std::vector<TcpObservation>& observations, const TcpCalibrationOptions& options,
             std::vector<TcpObservation>* usable, TcpInitialValue* initial, TcpCalibrationReport* report) {
  options.Check();
  check_observations(observations);
  *usable = usable_observations(observations, options.observability);
  report->num_observations = usable->size();
  report->observability = assess_pose_rotations(observations, options.observability);
  if (!report->observability.ok()) {
    report->status = report->observability.status;
    report->message = report->observability.message;
    return false;
  }
  if (options.initial_flange_from_scanner) {
    // With a given X the centre follows from a sphere fit of all points mapped to the base frame.
    std::vector<Vector3> base_points;
    for (const auto& observation : *usable) {
      for (const auto& p : observation.points_scanner_mm) {
        base_points.push_back(observation.base_from_flange * (*options.initial_flange_from_scanner * p));
      }
    }
    SphereFitOptions sphere_options;
    sphere_options.known_radius_mm = options.sphere_radius_mm;
    initial->flange_from_scanner = *options.initial_flange_from_scanner;
    initial->sphere_center_base_mm = fit_sphere(base_points, sphere_options).center_mm;
  } else {
    const auto found = find_initial_flange_from_scanner(*usable, options);
    if (!found) {
      report->status = TcpStatus::kNoInitialValue;
      report->message = "no profile gave a usable circle of the sphere";
      return false;
    }
    *initial = *found;
  }
  report->initial_flange_from_scanner = initial->flange_from_scanner;
  return true;
}

// Shared back half: residual, the residual check against the stated noise, the Jacobian-based observability
// check (refuse without a result), the result.
void finish(const std::vector<TcpObservation>& usable, const Isometry3& flange_from_scanner, const Vector3& centre,
            double radius, const TcpCalibrationOptions& options, TcpCalibrationReport* report) {
  report->sphere_center_base_mm = centre;
  report->sphere_radius_mm = radius;
  report->rms_residual_mm = rms_point_residual(usable, flange_from_scanner, centre, radius, &report->num_points);
  report->expected_rms_residual_mm = std::hypot(options.sensor_sigma_mm, options.robot_translation_sigma_mm);
  // The robust RMS (1.4826·MAD) of the same residuals: a few reflections must not fail the check, a wrong
  // radius moves every point.
  report->robust_rms_residual_mm = robust_sigma(point_residuals(usable, flange_from_scanner, centre, radius));
  report->residual_noise_ratio = report->robust_rms_residual_mm / report->expected_rms_residual_mm;
  report->observability = assess_tcp_observability(usable, flange_from_scanner, centre, radius, options.observability);
  if (!report->observability.ok()) {
    report->status = report->observability.status;
    report->message = report->observability.message;
    return;
  }
  if (options.max_residual_noise_ratio > 0.0 && report->residual_noise_ratio > options.max_residual_noise_ratio) {
    // Any profile fits a sphere of the wrong radius (a circle lies on spheres of every radius ≥ its own), but
    // the centres the poses give then disagree by millimetres: the residual, not the fit, shows it.
    char text[512];
    std::snprintf(text, sizeof text,
                  "the robust RMS point residual %.4g mm is %.1fx the %.4g mm the noise model predicts (sensor %.4g "
                  "mm, robot %.4g mm): the sphere radius (%.4g mm) may be wrong - estimate it (estimate_radius, "
                  "scancell-tool calibrate-tcp --estimate-radius) - or the stated noise is too small",
                  report->robust_rms_residual_mm, report->residual_noise_ratio, report->expected_rms_residual_mm,
                  options.sensor_sigma_mm, options.robot_translation_sigma_mm, radius);
    report->status = TcpStatus::kResidualTooLarge;
    report->message = text;
    return;
  }
  report->status = TcpStatus::kOk;
  report->flange_from_scanner = flange_from_scanner;
}

// Solves, and with estimate_noise alternates with the noise estimate until both σ settle (1 %).
TcpSolveResult solve_estimating_noise(const std::vector<TcpObservation>& usable, const TcpCalibrationOptions& options,
                                      TcpSolveResult (*solve)(const TcpPointProblem&, TcpPointState*),
                                      TcpPointProblem* problem, TcpPointState* state) {
  TcpSolveResult result = solve(*problem, state);
  if (!options.estimate_noise) return result;
  for (int iteration = 0; iteration < options.max_noise_iterations && result.converged; ++iteration) {
    const NoiseEstimate estimate = estimate_noise_components(usable, *problem, *state);
    const bool settled =
        std::abs(std::log(estimate.sensor_sigma_mm / problem->sensor_sigma_mm)) < 0.01 &&
        (!problem->model_pose_error ||
         std::abs(std::log(estimate.robot_translation_sigma_mm / problem->robot_translation_sigma_mm)) < 0.01);
    problem->sensor_sigma_mm = estimate.sensor_sigma_mm;
    problem->robot_translation_sigma_mm = estimate.robot_translation_sigma_mm;
    result = solve(*problem, state);
    if (settled) break;
  }
  return result;
}

}  // namespace

TcpCalibrationReport calibrate_tcp(const std::vector<TcpObservation>& observations,
                                   const TcpCalibrationOptions& options) {
  TcpCalibrationReport report;
  std::vector<TcpObservation> usable;
  TcpInitialValue initial;
  if (!prepare(observations, options, &usable, &initial, &report)) return report;

  TcpPointProblem problem;
  problem.observations = &usable;
  problem.sensor_sigma_mm = options.sensor_sigma_mm;
  problem.robot_translation_sigma_mm = options.robot_translation_sigma_mm;
  problem.model_pose_error = options.model_pose_error;
  problem.estimate_radius = options.estimate_radius;
  problem.radius_prior_mean_mm = options.sphere_radius_mm;
  problem.radius_prior_sigma_mm = options.radius_prior_sigma_mm;
  problem.translation_prior_mean_mm = initial.flange_from_scanner.translation();
  problem.translation_prior_sigma_mm = options.weak_translation_prior_sigma_mm;
  problem.max_iterations = options.max_iterations;
  TcpPointState state;
  state.rotation = Quaternion(initial.flange_from_scanner.linear());
  state.translation_mm = initial.flange_from_scanner.translation();
  state.center_mm = initial.sphere_center_base_mm;
  state.radius_mm = options.sphere_radius_mm;
  state.corrections_mm.assign(usable.size(), Vector3::Zero());
  const auto solve = options.use_ceres_point_solver ? solve_tcp_points_ceres : solve_tcp_points_schur_lm;

  // Plain least squares from the initial value, then a Huber loss at ~3 robust sigmas of its residuals.
  // Huber only after a plain fit: a robust loss from a far start stalls (and Cauchy diverges). Each stage
  // re-estimates the sensor and robot noise from the data (estimate_noise).
  TcpSolveResult solved = solve_estimating_noise(usable, options, solve, &problem, &state);
  if (solved.converged && options.huber_threshold_sigmas > 0.0) {
    std::vector<double> residuals = corrected_residuals_mm(usable, state);
    for (double& r : residuals) r /= problem.sensor_sigma_mm;
    // With the noise estimated, σ_sensor is already the residuals' robust σ (≈ 1 here) unless it sits at
    // its floor above noise-free residuals: then the threshold must not fall below the floor's 3σ.
    const double sigma = options.estimate_noise ? std::max(robust_sigma(residuals), 1.0) : robust_sigma(residuals);
    if (sigma > 0.0) {
      problem.huber_threshold = options.huber_threshold_sigmas * sigma;
      solved = solve_estimating_noise(usable, options, solve, &problem, &state);
    }
  }
  report.estimated_sensor_sigma_mm = problem.sensor_sigma_mm;
  report.estimated_robot_translation_sigma_mm = problem.model_pose_error ? problem.robot_translation_sigma_mm : 0.0;
  if (!solved.converged) {
    report.status = TcpStatus::kSolverFailed;
    report.message = "the solver did not converge: " + solved.message;
    return report;
  }
  const Isometry3 flange_from_scanner = geometry::make_isometry(state.rotation, state.translation_mm);
  finish(usable, flange_from_scanner, state.center_mm, state.radius_mm, options, &report);
  if (report.flange_from_scanner && options.compute_covariance) compute_covariances(usable, state, problem, &report);
  return report;
}

TcpCalibrationReport calibrate_tcp_paper(const std::vector<TcpObservation>& observations,
                                         const TcpCalibrationOptions& options) {
  TcpCalibrationReport report;
  std::vector<TcpObservation> usable;
  TcpInitialValue initial;
  if (!prepare(observations, options, &usable, &initial, &report)) return report;
  const auto euler = geometry::euler_zyx_from_rotation(initial.flange_from_scanner.linear());
  double angles[3] = {euler.anglez_rad, euler.angley_rad, euler.anglex_rad};
  Eigen::Vector3d t = initial.flange_from_scanner.translation();
  Eigen::Vector3d c = initial.sphere_center_base_mm;
  ceres::Problem problem;
  for (const auto& observation : usable) {
    for (const auto& p : observation.points_scanner_mm) {
      problem.AddResidualBlock(
          PaperAlgebraicSphereCost::Create(observation.base_from_flange, p, options.sphere_radius_mm), nullptr, angles,
          t.data(), c.data());
    }
  }
  ceres::Solver::Options solver_options = solver_options_for(options.max_iterations);
  solver_options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  report.estimated_sensor_sigma_mm = options.sensor_sigma_mm;
  report.estimated_robot_translation_sigma_mm = options.robot_translation_sigma_mm;
  if (summary.termination_type != ceres::CONVERGENCE) {
    report.status = TcpStatus::kSolverFailed;
    report.message = "the solver did not converge: " + summary.message;
    return report;
  }
  const Isometry3 flange_from_scanner =
      geometry::make_isometry(geometry::rotation_from_euler_zyx(angles[0], angles[1], angles[2]), t);
  finish(usable, flange_from_scanner, c, options.sphere_radius_mm, options, &report);
  return report;
}

double scanned_point_sigma_mm(const TcpCalibrationReport& report, const Vector3& point_scanner_mm) {
  if (!report.flange_from_scanner) return 0.0;
  const Vector3 rotated = report.flange_from_scanner->linear() * point_scanner_mm;
  Eigen::Matrix<double, 3, 6> jacobian;
  jacobian.leftCols<3>() << 0.0, rotated.z(), -rotated.y(), -rotated.z(), 0.0, rotated.x(), rotated.y(), -rotated.x(),
      0.0;
  jacobian.rightCols<3>().setIdentity();
  return std::sqrt(std::max(0.0, (jacobian * report.covariance * jacobian.transpose()).trace()));
}

}  // namespace scancell::calib
