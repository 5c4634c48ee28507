// The camera-to-robot time offset from a pair of passes over a sphere, and its 1σ against the truth.
#include "calib/time_offset_calibration.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

namespace scancell::calib {
namespace {

struct PassNoise {
  double sensor_mm = 0.0;       // per point, in the laser plane
  double pose_mm = 0.0;         // per profile, per axis: the robot's pose error, shared by its points
  double frame_jitter_s = 0.0;  // per profile: the frame's stamp error, a shift along the pass
};

constexpr double kRadiusMm = 15.38;

// A pass along `direction_sign`·x at `speed_mm_s` over a sphere at the origin, the laser plane normal to
// x, the scanner looking down −z (it sees the upper arc of each profile's circle), a profile every 0.2 mm.
// A frame stamped `offset_s` late gets the pose the flange had offset_s later: every point of the pass is
// placed speed·offset further along its direction.
TimeOffsetPass simulate_pass(double direction_sign, double speed_mm_s, double offset_s, const PassNoise& noise,
                             std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  TimeOffsetPass pass;
  pass.speed_mm_s = speed_mm_s;
  const Vector3 direction(direction_sign, 0.0, 0.0);
  for (double x = -0.9 * kRadiusMm; x <= 0.9 * kRadiusMm; x += 0.2) {
    const double rho = std::sqrt(kRadiusMm * kRadiusMm - x * x);
    const Vector3 profile_shift = direction * speed_mm_s * (offset_s + noise.frame_jitter_s * gauss(rng)) +
                                  noise.pose_mm * Vector3(gauss(rng), gauss(rng), gauss(rng));
    std::vector<Vector3> points;
    for (double phi = 0.35; phi <= M_PI - 0.35; phi += 0.07) {
      const Vector3 on_sphere(x, rho * std::cos(phi), rho * std::sin(phi));
      points.push_back(on_sphere + profile_shift + noise.sensor_mm * Vector3(0.0, gauss(rng), gauss(rng)));
    }
    pass.profiles_base_mm.push_back(std::move(points));
  }
  return pass;
}

TEST(TimeOffsetCalibration, ZeroNoiseRecoversTheOffset) {
  std::mt19937_64 rng(1);
  const auto forward = simulate_pass(1.0, 50.0, 0.004, {}, rng);
  const auto backward = simulate_pass(-1.0, 50.0, 0.004, {}, rng);
  const auto pair = estimate_time_offset_pair(forward, backward, Vector3::UnitX(), kRadiusMm);
  EXPECT_NEAR(pair.offset_s, 0.004, 1e-9);
  EXPECT_LT(pair.across_the_pass_mm, 1e-9);
  EXPECT_LT(pair.sigma_s, 1e-9);
}

// Issue 16: the 1σ of every calibration is checked against the truth. Three regimes: the robot's pose
// error and frame jitter shared by a profile's points (what a per-point covariance would miss), sensor
// noise only, and both.
TEST(TimeOffsetCalibration, UncertaintyMatchesTheSpreadOverSeeds) {
  constexpr int kTrials = 100;
  constexpr double kOffsetS = 0.0031;
  const struct {
    const char* name;
    PassNoise noise;
  } regimes[] = {
      {"pose and jitter", {0.0, 0.02, 0.0002}}, {"sensor only", {0.01, 0.0, 0.0}}, {"all", {0.01, 0.02, 0.0002}}};
  for (const auto& regime : regimes) {
    double sum = 0.0, error_sum = 0.0, sigma_sum = 0.0;
    for (int trial = 0; trial < kTrials; ++trial) {
      std::mt19937_64 rng(7000 + trial);
      std::vector<TimeOffsetPairEstimate> pairs;
      for (int pair = 0; pair < 2; ++pair) {
        const auto forward = simulate_pass(1.0, 50.0, kOffsetS, regime.noise, rng);
        const auto backward = simulate_pass(-1.0, 50.0, kOffsetS, regime.noise, rng);
        pairs.push_back(estimate_time_offset_pair(forward, backward, Vector3::UnitX(), kRadiusMm));
      }
      const auto estimate = combine_time_offset_pairs(pairs);
      ASSERT_GT(estimate.sigma_s, 0.0);
      sum += std::pow((estimate.offset_s - kOffsetS) / estimate.sigma_s, 2);
      error_sum += std::pow(estimate.offset_s - kOffsetS, 2);
      sigma_sum += estimate.sigma_s * estimate.sigma_s;
    }
    const double ratio = std::sqrt(sum / kTrials);
    std::printf(
        "time offset, %-16s %d trials of 2 pairs: RMS error %.2f us, RMS 1 sigma %.2f us, RMS error / 1 sigma %.2f\n",
        regime.name, kTrials, 1e6 * std::sqrt(error_sum / kTrials), 1e6 * std::sqrt(sigma_sum / kTrials), ratio);
    EXPECT_GT(ratio, 0.8) << regime.name;
    EXPECT_LT(ratio, 1.25) << regime.name;
  }
}

TEST(TimeOffsetCalibration, APassThatMissedTheSphereIsRefusedClearly) {
  std::mt19937_64 rng(2);
  const auto forward = simulate_pass(1.0, 50.0, 0.0, {}, rng);
  TimeOffsetPass empty;
  empty.speed_mm_s = 50.0;
  try {
    estimate_time_offset_pair(forward, empty, Vector3::UnitX(), kRadiusMm);
    FAIL() << "an empty pass was accepted";
  } catch (const std::invalid_argument& error) {
    EXPECT_EQ(std::string(error.what()), "backward pass: the pass saw 0 points of the sphere (at least 50 are needed)");
  }
  EXPECT_THROW(estimate_time_offset_pair(forward, forward, Vector3(1.0, 1.0, 0.0), kRadiusMm), std::invalid_argument);
}

}  // namespace
}  // namespace scancell::calib
