#pragma once
// Synthetic laser-stripe images for the stripe tests and benchmark: a straight line with a Gaussian
// cross-section, integrated over each pixel's area (exactly along the row by erf, 8 samples down it), on a
// linear background, with Gaussian sensor noise, rounded and clipped to the pixel format.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

namespace scancell::optics::testing {

struct StripeSpec {
  int width_px = 256;
  int height_px = 128;
  double centre_px = 128.0;     // stripe centre (column) at the middle row
  double tilt_deg = 0.0;        // from vertical
  double sigma_px = 2.0;        // perpendicular to the stripe
  double peak = 200.0;          // Gaussian amplitude above the background, DN
  double background = 0.0;      // DN at column 0 ...
  double background_slope = 0.0;  // ... plus this per column
  double noise_sigma = 2.0;     // DN
  double max_value = 255.0;     // clip level
  double scale = 1.0;           // multiply everything (256 for Mono16)

  // The true centre column of row y.
  double centre_at(int y) const {
    return centre_px + std::tan(tilt_deg * 3.14159265358979323846 / 180.0) * (y - 0.5 * (height_px - 1));
  }
};

template <typename Pixel>
std::vector<Pixel> render_stripe(const StripeSpec& spec, std::mt19937& random) {
  std::vector<Pixel> image(static_cast<size_t>(spec.width_px) * spec.height_px);
  std::normal_distribution<double> noise(0.0, spec.noise_sigma);
  const double tilt = spec.tilt_deg * 3.14159265358979323846 / 180.0;
  const double sigma_row = spec.sigma_px / std::cos(tilt);
  const double reach = 10.0 * sigma_row + 2.0;
  for (int y = 0; y < spec.height_px; ++y) {
    for (int x = 0; x < spec.width_px; ++x) {
      double stripe = 0.0;
      if (std::abs(x - spec.centre_at(y)) < reach) {
        constexpr int kSamples = 8;
        for (int s = 0; s < kSamples; ++s) {
          const double dy = (s + 0.5) / kSamples - 0.5;
          const double centre = spec.centre_at(y) + std::tan(tilt) * dy;
          const double k = 1.0 / (sigma_row * std::sqrt(2.0));
          // Mean of the Gaussian over [x - 0.5, x + 0.5] (the pixel's width), exactly.
          stripe += sigma_row * std::sqrt(3.14159265358979323846 / 2.0) *
                    (std::erf((x + 0.5 - centre) * k) - std::erf((x - 0.5 - centre) * k));
        }
        stripe /= kSamples;
      }
      const double value = (spec.background + spec.background_slope * x + spec.peak * stripe + noise(random)) * spec.scale;
      image[static_cast<size_t>(y) * spec.width_px + x] =
          static_cast<Pixel>(std::clamp(std::round(value), 0.0, spec.max_value * spec.scale));
    }
  }
  return image;
}

}  // namespace scancell::optics::testing
