#pragma once
// The improved TCP solver's point-level least squares (internal to tcp_calibration.cc and its tests):
// residuals (|R_i·(R·p + t) + t_i + τ_i − c| − r)/σ_sensor for every point, a prior τ_i/σ_robot per pose,
// optional radius and weak translation priors, plain or with a per-point Huber loss.
//
// Two solvers of the same problem:
//  - solve_tcp_points_schur_lm: Levenberg–Marquardt written here, accumulating the normal equations point by
//    point in one pass with each pose's τ_i eliminated by its 3×3 Schur complement, the rotation updated with
//    ceres::EigenQuaternionManifold::Plus. Hand-written because Ceres stores the full Jacobian (one row per
//    stripe point), zeroes it every iteration and preprocesses it on every solve; bench/tcp_calibration_bench.cc
//    compares the two (figures in bench/RESULTS.md).
//  - solve_tcp_points_ceres: the same problem in Ceres (one residual block per pose, DENSE_SCHUR), kept as the
//    reference the tests compare the hand-written solver with.

#include <string>
#include <vector>

#include <Eigen/Core>

#include "calib/tcp_calibration.h"
#include "geometry/rigid_transform.h"

namespace scancell::calib {

struct TcpPointProblem {
  const std::vector<TcpObservation>* observations = nullptr;
  double sensor_sigma_mm = 0.01;
  double robot_translation_sigma_mm = 0.02;
  bool model_pose_error = true;  // τ_i free with its prior; else held at zero
  bool estimate_radius = false;
  double radius_prior_mean_mm = 0.0;
  double radius_prior_sigma_mm = 0.05;
  Vector3 translation_prior_mean_mm = Vector3::Zero();
  double translation_prior_sigma_mm = 1000.0;
  // Huber threshold on the normalised residual (units of σ_sensor); 0: plain least squares.
  double huber_threshold = 0.0;
  int max_iterations = 100;
  // Tries per iteration, each with 10× the damping, before the LM gives up without converging.
  int max_step_attempts = 20;
};

// How a solve ended. Only `converged` means the optimum was reached: the undamped Gauss–Newton step would
// lower the cost by less than the cost's rounding. Rejected steps or the iteration limit are not convergence.
struct TcpSolveResult {
  bool converged = false;
  int iterations = 0;
  std::string message;  // why it did not converge (empty when converged)
};

struct TcpPointState {
  geometry::Quaternion rotation = geometry::Quaternion::Identity();  // flange_from_scanner's rotation
  Vector3 translation_mm = Vector3::Zero();                          // flange_from_scanner's translation
  Vector3 center_mm = Vector3::Zero();                               // sphere centre in base
  double radius_mm = 0.0;
  std::vector<Vector3> corrections_mm;  // τ_i, one per observation
};

// Both update the state in place and say whether they converged.
TcpSolveResult solve_tcp_points_schur_lm(const TcpPointProblem& problem, TcpPointState* state);
TcpSolveResult solve_tcp_points_ceres(const TcpPointProblem& problem, TcpPointState* state);

// One pose's block of the normal equations in the tangent coordinates [δ rotation (left perturbation, flange
// frame), δt, δc, δr] (A, 10 columns) and τ_i (B, 3 columns), from the point residuals only (no priors).
struct PoseNormalEquations {
  Eigen::Matrix<double, 10, 10> a_t_a = Eigen::Matrix<double, 10, 10>::Zero();
  Eigen::Matrix<double, 10, 3> a_t_b = Eigen::Matrix<double, 10, 3>::Zero();
  Eigen::Matrix3d b_t_b = Eigen::Matrix3d::Zero();
  Eigen::Matrix<double, 10, 1> a_t_r = Eigen::Matrix<double, 10, 1>::Zero();
  Eigen::Vector3d b_t_r = Eigen::Vector3d::Zero();
  double half_squared_norm = 0.0;  // ½ Σ r̃²
};
PoseNormalEquations pose_normal_equations(const TcpObservation& observation, const TcpPointState& state,
                                          const Vector3& correction, double sensor_sigma_mm, double huber_threshold);

// The same block for the M-estimator's own equations (for its covariance and the noise estimate): the score
// Σ ψ(r̃)·∂r̃ and the Hessian Σ ψ'(r̃)·∂r̃·∂r̃ᵀ of Huber's loss on the normalised residual r̃ (ψ' = 1 inside the
// threshold, 0 outside; with threshold 0 these are the plain least-squares normal equations), where r̃ is
// the raw residual ÷ σ_sensor. half_squared_norm is ½ Σ r̃² of the raw residuals.
PoseNormalEquations pose_estimating_equations(const TcpObservation& observation, const TcpPointState& state,
                                              const Vector3& correction, double sensor_sigma_mm,
                                              double huber_threshold);

}  // namespace scancell::calib
