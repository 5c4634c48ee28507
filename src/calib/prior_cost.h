#pragma once
// A Gaussian prior (x − mean)/σ on an N-vector parameter block, with its analytic Jacobian: the per-pose
// corrections, weak priors and angle-offset priors of the TCP and turntable problems.

#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

namespace scancell::calib {

template <int N>
class GaussianPriorCost final : public ceres::SizedCostFunction<N, N> {
 public:
  GaussianPriorCost(const Eigen::Matrix<double, N, 1>& mean, double sigma) : mean_(mean), inverse_sigma_(1.0 / sigma) {}
  static ceres::CostFunction* Create(const Eigen::Matrix<double, N, 1>& mean, double sigma) {
    return new GaussianPriorCost(mean, sigma);
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    for (int k = 0; k < N; ++k) residuals[k] = (parameters[0][k] - mean_(k)) * inverse_sigma_;
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, N, N, Eigen::RowMajor>>{jacobians[0]} =
          Eigen::Matrix<double, N, N>::Identity() * inverse_sigma_;
    }
    return true;
  }

 private:
  Eigen::Matrix<double, N, 1> mean_;
  double inverse_sigma_;
};

}  // namespace scancell::calib
