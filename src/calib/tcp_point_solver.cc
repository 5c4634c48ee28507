#include "calib/tcp_point_solver.h"

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <string>

#include "calib/prior_cost.h"

namespace scancell::calib {

namespace {

using geometry::Matrix3;
using geometry::Quaternion;
using Matrix10 = Eigen::Matrix<double, 10, 10>;
using Vector10 = Eigen::Matrix<double, 10, 1>;

Matrix3 skew(const Vector3& v) {
  Matrix3 m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}

// Huber inside a residual: r̃ = sign(r)·√ρ(r²) and d r̃ / d r. Σ r̃² is exactly Huber's objective.
inline void huberise(double raw, double threshold, double* value, double* slope) {
  *value = raw;
  *slope = 1.0;
  if (threshold > 0.0 && std::abs(raw) > threshold) {
    const double root = std::sqrt(2.0 * threshold * std::abs(raw) - threshold * threshold);
    *value = raw > 0.0 ? root : -root;
    *slope = threshold / root;
  }
}

// The same residuals for all points of one pose as a Ceres cost function, with analytic derivatives
// (parameters q in Eigen x,y,z,w order on EigenQuaternionManifold, t, c, τ_i, r).
class TcpPoseSphereDistanceCost final : public ceres::CostFunction {
 public:
  TcpPoseSphereDistanceCost(const TcpObservation* observation, double sensor_sigma_mm, double huber_threshold)
      : observation_(observation), inverse_sigma_(1.0 / sensor_sigma_mm), huber_threshold_(huber_threshold) {
    set_num_residuals(static_cast<int>(observation_->points_scanner_mm.size()));
    for (int size : {4, 3, 3, 3, 1}) mutable_parameter_block_sizes()->push_back(size);
  }
  static ceres::CostFunction* Create(const TcpObservation* observation, double sensor_sigma_mm,
                                     double huber_threshold) {
    return new TcpPoseSphereDistanceCost(observation, sensor_sigma_mm, huber_threshold);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Vector3> v(parameters[0]);
    const double w = parameters[0][3];
    const Matrix3& flange_rotation = observation_->base_from_flange.linear();
    const Vector3 offset = flange_rotation * Eigen::Map<const Vector3>(parameters[1]) +
                           observation_->base_from_flange.translation() + Eigen::Map<const Vector3>(parameters[3]) -
                           Eigen::Map<const Vector3>(parameters[2]);
    const double radius = parameters[4][0];
    const auto& points = observation_->points_scanner_mm;
    for (std::size_t k = 0; k < points.size(); ++k) {
      const Vector3& p = points[k];
      // R(q)·p for a unit quaternion, written so its derivative is simple: p + 2w(v×p) + 2v×(v×p).
      const Vector3 v_cross_p = v.cross(p);
      const Vector3 d = flange_rotation * (p + 2.0 * w * v_cross_p + 2.0 * v.cross(v_cross_p)) + offset;
      const double distance = std::max(d.norm(), 1e-12);
      double slope;
      huberise((distance - radius) * inverse_sigma_, huber_threshold_, &residuals[k], &slope);
      if (!jacobians) continue;
      const Vector3 u = d / distance * (inverse_sigma_ * slope);
      const Eigen::RowVector3d u_flange = (flange_rotation.transpose() * u).transpose();
      if (jacobians[0]) {
        const Matrix3 d_rotated_dv =
            -2.0 * w * skew(p) + 2.0 * (v.dot(p) * Matrix3::Identity() + v * p.transpose() - 2.0 * p * v.transpose());
        const Eigen::RowVector3d dv = u_flange * d_rotated_dv;
        double* row = jacobians[0] + 4 * k;
        row[0] = dv(0);
        row[1] = dv(1);
        row[2] = dv(2);
        row[3] = u_flange.dot(2.0 * v_cross_p);
      }
      if (jacobians[1]) Eigen::Map<Eigen::RowVector3d>{jacobians[1] + 3 * k} = u_flange;
      if (jacobians[2]) Eigen::Map<Eigen::RowVector3d>{jacobians[2] + 3 * k} = -u.transpose();
      if (jacobians[3]) Eigen::Map<Eigen::RowVector3d>{jacobians[3] + 3 * k} = u.transpose();
      if (jacobians[4]) jacobians[4][k] = -inverse_sigma_ * slope;
    }
    return true;
  }

 private:
  const TcpObservation* observation_;
  double inverse_sigma_;
  double huber_threshold_;
};

double prior_half_squared_norm(const TcpPointProblem& problem, const TcpPointState& state) {
  double sum = 0.0;
  if (problem.model_pose_error) {
    for (const auto& tau : state.corrections_mm) sum += tau.squaredNorm();
    sum /= problem.robot_translation_sigma_mm * problem.robot_translation_sigma_mm;
  }
  sum += (state.translation_mm - problem.translation_prior_mean_mm).squaredNorm() /
         (problem.translation_prior_sigma_mm * problem.translation_prior_sigma_mm);
  if (problem.estimate_radius && problem.radius_prior_sigma_mm > 0.0) {
    sum += std::pow((state.radius_mm - problem.radius_prior_mean_mm) / problem.radius_prior_sigma_mm, 2);
  }
  return 0.5 * sum;
}

// The cost and (in *rounding) the size of its rounding error: each normalised residual is computed from
// coordinates of the size of the base-frame points, to a few ulps of them.
double total_cost(const TcpPointProblem& problem, const TcpPointState& state, double* rounding = nullptr) {
  double cost = prior_half_squared_norm(problem, state);
  double error = 0.0;
  const double inverse_sigma = 1.0 / problem.sensor_sigma_mm;
  const Matrix3 rotation = state.rotation.toRotationMatrix();
  const auto& observations = *problem.observations;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    const Isometry3& pose = observations[i].base_from_flange;
    const Matrix3 base_rotation = pose.linear() * rotation;
    const Vector3 offset =
        pose.linear() * state.translation_mm + pose.translation() + state.corrections_mm[i] - state.center_mm;
    const double scale = 8.0 * std::numeric_limits<double>::epsilon() * inverse_sigma *
                         (pose.translation().norm() + state.translation_mm.norm() + state.center_mm.norm());
    for (const auto& p : observations[i].points_scanner_mm) {
      double value, slope;
      huberise(((base_rotation * p + offset).norm() - state.radius_mm) * inverse_sigma, problem.huber_threshold, &value,
               &slope);
      cost += 0.5 * value * value;
      error += value * value * scale * scale;
    }
  }
  // The points' rounding errors are independent: they add in quadrature.
  if (rounding) *rounding = std::sqrt(error) + 4.0 * std::numeric_limits<double>::epsilon() * cost;
  return cost;
}

}  // namespace

PoseNormalEquations pose_normal_equations(const TcpObservation& observation, const TcpPointState& state,
                                          const Vector3& correction, double sensor_sigma_mm, double huber_threshold) {
  PoseNormalEquations equations;
  const double inverse_sigma = 1.0 / sensor_sigma_mm;
  const Matrix3 rotation = state.rotation.toRotationMatrix();
  const Matrix3& flange_rotation = observation.base_from_flange.linear();
  const Vector3 offset = flange_rotation * state.translation_mm + observation.base_from_flange.translation() +
                         correction - state.center_mm;
  Vector10 row;
  for (const auto& p : observation.points_scanner_mm) {
    const Vector3 rotated = rotation * p;
    const Vector3 d = flange_rotation * rotated + offset;
    const double distance = std::max(d.norm(), 1e-12);
    double value, slope;
    huberise((distance - state.radius_mm) * inverse_sigma, huber_threshold, &value, &slope);
    const Vector3 u = d / distance * (inverse_sigma * slope);  // d r̃ / d(base point)
    const Vector3 u_flange = flange_rotation.transpose() * u;
    // Left perturbation R ← exp([δ]×)·R: d(R·p)/dδ = −[R·p]×, so d r̃/dδ = ((R·p) × u_flange)ᵀ.
    row << rotated.cross(u_flange), u_flange, -u, -inverse_sigma * slope;
    equations.a_t_a.selfadjointView<Eigen::Lower>().rankUpdate(row);
    equations.a_t_b.noalias() += row * u.transpose();
    equations.b_t_b.selfadjointView<Eigen::Lower>().rankUpdate(u);
    equations.a_t_r += value * row;
    equations.b_t_r += value * u;
    equations.half_squared_norm += 0.5 * value * value;
  }
  equations.a_t_a = equations.a_t_a.selfadjointView<Eigen::Lower>();
  equations.b_t_b = equations.b_t_b.selfadjointView<Eigen::Lower>();
  return equations;
}

PoseNormalEquations pose_estimating_equations(const TcpObservation& observation, const TcpPointState& state,
                                              const Vector3& correction, double sensor_sigma_mm,
                                              double huber_threshold) {
  PoseNormalEquations equations;
  const double inverse_sigma = 1.0 / sensor_sigma_mm;
  const Matrix3 rotation = state.rotation.toRotationMatrix();
  const Matrix3& flange_rotation = observation.base_from_flange.linear();
  const Vector3 offset = flange_rotation * state.translation_mm + observation.base_from_flange.translation() +
                         correction - state.center_mm;
  Vector10 row;
  for (const auto& p : observation.points_scanner_mm) {
    const Vector3 rotated = rotation * p;
    const Vector3 d = flange_rotation * rotated + offset;
    const double distance = std::max(d.norm(), 1e-12);
    const double residual = (distance - state.radius_mm) * inverse_sigma;
    const bool inside = huber_threshold <= 0.0 || std::abs(residual) <= huber_threshold;
    const double psi = inside ? residual : (residual > 0.0 ? huber_threshold : -huber_threshold);
    const Vector3 u = d / distance * inverse_sigma;
    const Vector3 u_flange = flange_rotation.transpose() * u;
    row << rotated.cross(u_flange), u_flange, -u, -inverse_sigma;
    if (inside) {
      equations.a_t_a.selfadjointView<Eigen::Lower>().rankUpdate(row);
      equations.a_t_b.noalias() += row * u.transpose();
      equations.b_t_b.selfadjointView<Eigen::Lower>().rankUpdate(u);
    }
    equations.a_t_r += psi * row;
    equations.b_t_r += psi * u;
    equations.half_squared_norm += 0.5 * residual * residual;
  }
  equations.a_t_a = equations.a_t_a.selfadjointView<Eigen::Lower>();
  equations.b_t_b = equations.b_t_b.selfadjointView<Eigen::Lower>();
  return equations;
}

TcpSolveResult solve_tcp_points_schur_lm(const TcpPointProblem& problem, TcpPointState* state) {
  const auto& observations = *problem.observations;
  const std::size_t poses = observations.size();
  state->corrections_mm.resize(poses, Vector3::Zero());
  const double tau_information = 1.0 / (problem.robot_translation_sigma_mm * problem.robot_translation_sigma_mm);
  const double translation_information =
      1.0 / (problem.translation_prior_sigma_mm * problem.translation_prior_sigma_mm);
  const ceres::EigenQuaternionManifold quaternion_manifold;
  double lambda = 1e-4;
  double rounding = 0.0;
  double cost = total_cost(problem, *state, &rounding);
  std::vector<PoseNormalEquations> blocks(poses);
  TcpSolveResult result;
  // Solves the damped normal equations (τ_i eliminated per pose); fills the τ_i parts and returns the step.
  std::vector<Matrix3> tau_inverse(poses);
  std::vector<Vector3> tau_gradient(poses);
  const auto damped_step = [&](const Matrix10& hessian, const Vector10& gradient, double damping) {
    Matrix10 reduced = hessian;
    reduced.diagonal() += damping * hessian.diagonal().cwiseMax(1e-12);
    Vector10 reduced_gradient = gradient;
    if (problem.model_pose_error) {
      for (std::size_t i = 0; i < poses; ++i) {
        Matrix3 m = blocks[i].b_t_b + tau_information * Matrix3::Identity();
        m.diagonal() += damping * m.diagonal();
        tau_inverse[i] = m.inverse();
        reduced -= blocks[i].a_t_b * tau_inverse[i] * blocks[i].a_t_b.transpose();
        reduced_gradient -= blocks[i].a_t_b * tau_inverse[i] * tau_gradient[i];
      }
    }
    return Vector10(-reduced.ldlt().solve(reduced_gradient));
  };
  for (int iteration = 0;; ++iteration) {
    result.iterations = iteration;
    // Normal equations of the global parameters with every τ_i eliminated (Schur complement per pose).
    Matrix10 hessian = Matrix10::Zero();
    Vector10 gradient = Vector10::Zero();
    for (std::size_t i = 0; i < poses; ++i) {
      blocks[i] = pose_normal_equations(observations[i], *state, state->corrections_mm[i], problem.sensor_sigma_mm,
                                        problem.huber_threshold);
      if (!problem.estimate_radius) blocks[i].a_t_b.row(9).setZero();  // a held radius couples to nothing
      hessian += blocks[i].a_t_a;
      gradient += blocks[i].a_t_r;
    }
    hessian.block<3, 3>(3, 3) += translation_information * Matrix3::Identity();
    gradient.segment<3>(3) += translation_information * (state->translation_mm - problem.translation_prior_mean_mm);
    if (problem.estimate_radius) {
      const double information = problem.radius_prior_sigma_mm > 0.0
                                     ? 1.0 / (problem.radius_prior_sigma_mm * problem.radius_prior_sigma_mm)
                                     : 0.0;
      hessian(9, 9) += information;
      gradient(9) += information * (state->radius_mm - problem.radius_prior_mean_mm);
    } else {
      hessian.row(9).setZero();
      hessian.col(9).setZero();
      hessian(9, 9) = 1.0;
      gradient(9) = 0.0;
    }
    for (std::size_t i = 0; i < poses; ++i) {
      tau_gradient[i] = problem.model_pose_error ? Vector3(blocks[i].b_t_r + tau_information * state->corrections_mm[i])
                                                 : Vector3::Zero();
    }
    // Converged when the undamped Gauss–Newton step would lower the cost by less than its rounding (or by
    // less than 1e-12: a step of ~1e-6 standard errors): the predicted decrease is −(gᵀδ + ½δᵀHδ) = −½gᵀδ
    // at the Gauss–Newton step (τ_i included).
    const Vector10 newton = damped_step(hessian, gradient, 0.0);
    if (!newton.allFinite() || !std::isfinite(cost)) {
      result.message = "the cost or the Gauss-Newton step is not finite";
      return result;
    }
    double predicted_decrease = -0.5 * gradient.dot(newton);
    if (problem.model_pose_error) {
      for (std::size_t i = 0; i < poses; ++i) {
        const Vector3 tau_step = -tau_inverse[i] * (tau_gradient[i] + blocks[i].a_t_b.transpose() * newton);
        predicted_decrease -= 0.5 * tau_gradient[i].dot(tau_step);
      }
    }
    const double tolerance = std::max(1e-12, rounding);
    if (predicted_decrease <= tolerance) {
      result.converged = true;
      return result;
    }
    if (iteration >= problem.max_iterations) {
      result.message = "no convergence in " + std::to_string(problem.max_iterations) +
                       " iterations (the Gauss-Newton step still predicts a decrease of " +
                       std::to_string(predicted_decrease) + " in a cost of " + std::to_string(cost) + ")";
      return result;
    }
    bool improved = false;
    for (int attempt = 0; attempt < problem.max_step_attempts && !improved; ++attempt) {
      const Vector10 step = damped_step(hessian, gradient, lambda);
      if (!step.allFinite()) {
        result.message = "the damped step is not finite";
        return result;
      }
      TcpPointState trial = *state;
      double rotated[4];
      const double current[4] = {state->rotation.x(), state->rotation.y(), state->rotation.z(), state->rotation.w()};
      // The manifold's tangent δ is half the rotation vector (q(δ) = [sin|δ|·δ/|δ|, cos|δ|] turns by 2|δ|),
      // and its Plus multiplies on the left, as the Jacobian's perturbation does.
      const Vector3 half_rotation = 0.5 * step.head<3>();
      quaternion_manifold.Plus(current, half_rotation.data(), rotated);
      trial.rotation = Quaternion(rotated[3], rotated[0], rotated[1], rotated[2]).normalized();
      trial.translation_mm += step.segment<3>(3);
      trial.center_mm += step.segment<3>(6);
      if (problem.estimate_radius) trial.radius_mm += step(9);
      if (problem.model_pose_error) {
        for (std::size_t i = 0; i < poses; ++i) {
          trial.corrections_mm[i] -= tau_inverse[i] * (tau_gradient[i] + blocks[i].a_t_b.transpose() * step);
        }
      }
      double trial_rounding = 0.0;
      const double trial_cost = total_cost(problem, trial, &trial_rounding);
      if (trial_cost <= cost) {
        *state = std::move(trial);
        cost = trial_cost;
        rounding = trial_rounding;
        lambda = std::max(lambda / 10.0, 1e-12);
        improved = true;
      } else {
        lambda *= 10.0;
      }
    }
    if (!improved) {
      // Every damped step raised the cost while the Gauss–Newton step predicts a real decrease: not an optimum.
      result.message = "no step lowered the cost in " + std::to_string(problem.max_step_attempts) +
                       " tries (the Gauss-Newton step predicts a decrease of " + std::to_string(predicted_decrease) +
                       " in a cost of " + std::to_string(cost) + ")";
      return result;
    }
  }
}

TcpSolveResult solve_tcp_points_ceres(const TcpPointProblem& problem, TcpPointState* state) {
  const auto& observations = *problem.observations;
  state->corrections_mm.resize(observations.size(), Vector3::Zero());
  double q[4] = {state->rotation.x(), state->rotation.y(), state->rotation.z(), state->rotation.w()};
  ceres::Problem ceres_problem;
  auto* ordering = new ceres::ParameterBlockOrdering;
  for (std::size_t i = 0; i < observations.size(); ++i) {
    ceres_problem.AddResidualBlock(
        TcpPoseSphereDistanceCost::Create(&observations[i], problem.sensor_sigma_mm, problem.huber_threshold), nullptr,
        q, state->translation_mm.data(), state->center_mm.data(), state->corrections_mm[i].data(), &state->radius_mm);
    if (problem.model_pose_error) {
      ceres_problem.AddResidualBlock(GaussianPriorCost<3>::Create(Vector3::Zero(), problem.robot_translation_sigma_mm),
                                     nullptr, state->corrections_mm[i].data());
    } else {
      ceres_problem.SetParameterBlockConstant(state->corrections_mm[i].data());
    }
    ordering->AddElementToGroup(state->corrections_mm[i].data(), 0);
  }
  ceres_problem.AddResidualBlock(
      GaussianPriorCost<3>::Create(problem.translation_prior_mean_mm, problem.translation_prior_sigma_mm), nullptr,
      state->translation_mm.data());
  if (problem.estimate_radius && problem.radius_prior_sigma_mm > 0.0) {
    ceres_problem.AddResidualBlock(
        GaussianPriorCost<1>::Create(Eigen::Matrix<double, 1, 1>(problem.radius_prior_mean_mm),
                                     problem.radius_prior_sigma_mm),
        nullptr, &state->radius_mm);
  } else if (!problem.estimate_radius) {
    ceres_problem.SetParameterBlockConstant(&state->radius_mm);
  }
  ceres_problem.SetManifold(q, new ceres::EigenQuaternionManifold());
  for (double* block : {q, state->translation_mm.data(), state->center_mm.data(), &state->radius_mm}) {
    ordering->AddElementToGroup(block, 1);
  }
  ceres::Solver::Options options;
  options.max_num_iterations = problem.max_iterations;
  options.linear_solver_type = ceres::DENSE_SCHUR;
  options.linear_solver_ordering.reset(ordering);
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  options.function_tolerance = 1e-14;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-14;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &ceres_problem, &summary);
  state->rotation = Quaternion(q[3], q[0], q[1], q[2]).normalized();
  TcpSolveResult result;
  result.iterations = static_cast<int>(summary.iterations.size());
  result.converged = summary.termination_type == ceres::CONVERGENCE;
  if (!result.converged) result.message = summary.message;
  return result;
}

}  // namespace scancell::calib
