#include "optics/stripe_extractor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

namespace scancell::optics {
namespace {

// Thresholds in DN of the image being processed.
struct LineParameters {
  int window;             // half-width
  int background_samples;
  float min_peak_height;
  float double_peak_ratio;
  float min_width_px;
  float max_width_px;
  float fit_floor_fraction;
  int saturation_level;
};

// Mean of line[first, last] clipped to [0, n); returns false when the range is empty.
template <typename Pixel>
bool side_mean(const Pixel* line, int n, int first, int last, float& mean, float& centre) {
  first = std::max(first, 0);
  last = std::min(last, n - 1);
  if (last < first) return false;
  int sum = 0;
  for (int i = first; i <= last; ++i) sum += line[i];
  mean = static_cast<float>(sum) / static_cast<float>(last - first + 1);
  centre = 0.5f * static_cast<float>(first + last);
  return true;
}

// The local linear background around `centre`: the means of background_samples pixels just outside
// [centre - window, centre + window] on each side, joined by a line (one side alone where the other is
// cut off by the line's end). Returns the background as offset + slope * (x - centre).
template <typename Pixel>
void local_background(const Pixel* line, int n, int centre, const LineParameters& p, float& offset, float& slope) {
  float left = 0, left_x = 0, right = 0, right_x = 0;
  const bool has_left = side_mean(line, n, centre - p.window - p.background_samples, centre - p.window - 1, left, left_x);
  const bool has_right = side_mean(line, n, centre + p.window + 1, centre + p.window + p.background_samples, right, right_x);
  slope = 0.0f;
  if (has_left && has_right) {
    slope = (right - left) / (right_x - left_x);
    offset = left + slope * (static_cast<float>(centre) - left_x);
  } else if (has_left) {
    offset = left;
  } else if (has_right) {
    offset = right;
  } else {
    offset = 0.0f;
  }
}

// Line maxima by chunks of kChunk pixels: one pass over the line (a fixed-length max reduction per chunk,
// which the compiler turns into vector max instructions), after which the line's maximum, its position
// and the strongest competitor outside any window come from the few chunk maxima and at most three
// partial chunks. A plain scalar search for the maximum's position cost half the time per line.
constexpr int kChunk = 64;

template <typename Pixel>
void chunk_maxima(const Pixel* line, int n, int* maxima) {
  const int full = n / kChunk;
  for (int c = 0; c < full; ++c) {
    const Pixel* chunk = line + c * kChunk;
    Pixel best = 0;
    for (int k = 0; k < kChunk; ++k) best = std::max(best, chunk[k]);
    maxima[c] = best;
  }
  if (full * kChunk < n) {
    Pixel best = 0;
    for (int i = full * kChunk; i < n; ++i) best = std::max(best, line[i]);
    maxima[full] = best;
  }
}

template <typename Pixel>
int max_value(const Pixel* line, int first, int last) {
  Pixel best = 0;
  for (int i = first; i < last; ++i) best = std::max(best, line[i]);
  return best;
}
template <typename Pixel>
int find_value(const Pixel* line, int first, int last, int value) {
  for (int i = first; i < last; ++i) {
    if (line[i] == value) return i;
  }
  return -1;
}

// Maximum of line[first, last) from the chunk maxima plus the partial chunks at both ends.
template <typename Pixel>
int range_max(const Pixel* line, const int* maxima, int first, int last) {
  if (last <= first) return 0;
  const int first_full = (first + kChunk - 1) / kChunk, end_full = last / kChunk;
  if (first_full >= end_full) return max_value(line, first, last);
  int best = std::max(max_value(line, first, first_full * kChunk), max_value(line, end_full * kChunk, last));
  for (int c = first_full; c < end_full; ++c) best = std::max(best, maxima[c]);
  return best;
}

// First position of `value` in line[first, last), searching only chunks whose maximum reaches it.
template <typename Pixel>
int find_in_chunks(const Pixel* line, const int* maxima, int first, int last, int value) {
  for (int i = first; i < last;) {
    const int c = i / kChunk;
    const int chunk_end = std::min(last, (c + 1) * kChunk);
    if (maxima[c] >= value) {
      const int found = find_value(line, i, chunk_end, value);
      if (found >= 0) return found;
    }
    i = chunk_end;
  }
  return -1;
}

// Natural log for v >= 1, branch-free so the fit loop vectorises: v = m 2^e with m in [√½, √2), and
// ln m = 2 atanh(t), t = (m − 1)/(m + 1), |t| <= 0.172, by its series to t⁹ (error < 4e-8, far below the
// ~1e-2 noise of ln I). glibc's logf is exact but a call per pixel, which does not vectorise.
inline float fast_log(float v) {
  std::uint32_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  // Shift the exponent so that the mantissa lands in [√½, √2): add the bits of (√2 − 1)·2^23 first.
  const std::uint32_t shifted = bits + 0x3504F3u - 0x3F800000u;  // 0x3504F3 = (√2 − 1) · 2^23
  const int exponent = static_cast<int>(shifted) >> 23;
  const std::uint32_t mantissa_bits = (shifted & 0x7FFFFFu) + 0x3F800000u - 0x3504F3u;
  float m;
  std::memcpy(&m, &mantissa_bits, sizeof m);
  const float t = (m - 1.0f) / (m + 1.0f), t2 = t * t;
  const float series = 2.0f * t * (1.0f + t2 * (1.0f / 3 + t2 * (1.0f / 5 + t2 * (1.0f / 7 + t2 * (1.0f / 9)))));
  return static_cast<float>(exponent) * 0.69314718f + series;
}

// Weighted least-squares parabola through ln(I − background) over [centre − window, centre + window],
// weights ((I − background)/height)², saturated and sub-floor pixels left out (weight 0). The window is
// processed branch-free in float (the compiler vectorises it); the 3x3 solve is in double. On success
// sets the sub-pixel position, the amplitude and the Gaussian σ.
template <typename Pixel>
bool gaussian_fit(const Pixel* line, int n, int centre, float bg_offset, float bg_slope, float floor_value,
                  float height, const LineParameters& p, double& position, double& amplitude, double& sigma) {
  float s0 = 0, s1 = 0, s2 = 0, s3 = 0, s4 = 0, t0 = 0, t1 = 0, t2 = 0;
  int used = 0;
  const int first = std::max(0, centre - p.window), last = std::min(n - 1, centre + p.window);
  const float inverse_height = 1.0f / height;
  const float saturation = static_cast<float>(p.saturation_level);
  // Two simple loops the compiler vectorises: an element-wise map into small arrays (weights and logs,
  // lanes outside the window or the usable range get weight 0), then the reductions. The common window
  // (2 W + 1 <= 16, not at the line's end) runs as a fixed 16-lane loop, without a scalar epilogue.
  constexpr int kLanes = 16;
  alignas(64) float weight[kLanes], log_value[kLanes], lane_x[kLanes];
  auto map_lane = [&](int k, float raw, bool inside) {
    const float x = static_cast<float>(first + k - centre);
    const float value = raw - (bg_offset + bg_slope * x);
    const bool use = inside & (value >= floor_value) & (raw < saturation);
    const float relative = value * inverse_height;
    weight[k] = use ? relative * relative : 0.0f;
    log_value[k] = fast_log(std::max(value, 1.0f));
    lane_x[k] = x;
  };
  const int count = last - first + 1;
  if (count <= kLanes && first + kLanes <= n) {
    const Pixel* window = line + first;
#pragma omp simd
    for (int k = 0; k < kLanes; ++k) map_lane(k, static_cast<float>(window[k]), k < count);
  } else {
    // Near the line's end or a wide window: the same, lane by lane, in blocks of kLanes.
    for (int block = 0; block < count; block += kLanes) {
      for (int k = 0; k < kLanes; ++k) {
        const int i = block + k;
        map_lane(k, i < count ? static_cast<float>(line[first + i]) : 0.0f, i < count);
        lane_x[k] += static_cast<float>(block);
        if (i >= count) weight[k] = 0.0f;
      }
      if (block + kLanes < count) {
#pragma omp simd reduction(+ : s0, s1, s2, s3, s4, t0, t1, t2, used)
        for (int k = 0; k < kLanes; ++k) {
          const float w = weight[k], x = lane_x[k], l = log_value[k], x2 = x * x;
          s0 += w; s1 += w * x; s2 += w * x2; s3 += w * x2 * x; s4 += w * x2 * x2;
          t0 += w * l; t1 += w * l * x; t2 += w * l * x2;
          used += w > 0.0f ? 1 : 0;
        }
      }
    }
  }
#pragma omp simd reduction(+ : s0, s1, s2, s3, s4, t0, t1, t2, used)
  for (int k = 0; k < kLanes; ++k) {
    const float w = weight[k], x = lane_x[k], l = log_value[k], x2 = x * x;
    s0 += w;
    s1 += w * x;
    s2 += w * x2;
    s3 += w * x2 * x;
    s4 += w * x2 * x2;
    t0 += w * l;
    t1 += w * l * x;
    t2 += w * l * x2;
    used += w > 0.0f ? 1 : 0;
  }
  if (used < 3) return false;
  // Solve [s0 s1 s2; s1 s2 s3; s2 s3 s4] [a b c]ᵀ = [t0 t1 t2]ᵀ by Cramer's rule (3x3, symmetric).
  const double m00 = double(s2) * s4 - double(s3) * s3, m01 = double(s1) * s4 - double(s2) * s3,
               m02 = double(s1) * s3 - double(s2) * s2;
  const double determinant = s0 * m00 - s1 * m01 + s2 * m02;
  if (!(std::abs(determinant) > 1e-9 * double(s0) * s0 * s0)) return false;
  const double a = (t0 * m00 - s1 * (double(t1) * s4 - double(s3) * t2) + s2 * (double(t1) * s3 - double(s2) * t2)) / determinant;
  const double b = (s0 * (double(t1) * s4 - double(s3) * t2) - t0 * m01 + s2 * (double(s1) * t2 - double(t1) * s2)) / determinant;
  const double c = (s0 * (double(s2) * t2 - double(s3) * t1) - s1 * (double(s1) * t2 - double(s2) * t1) + t0 * m02) / determinant;
  if (!(c < 0.0)) return false;
  const double offset = -b / (2.0 * c);
  if (!(std::abs(offset) <= 0.5 * p.window)) return false;
  position = centre + offset;
  sigma = std::sqrt(-1.0 / (2.0 * c));
  amplitude = std::exp(a - b * b / (4.0 * c));
  return true;
}

template <typename Pixel>
void extract_line(const Pixel* line, int n, const LineParameters& p, int* maxima, StripePoint& point,
                  float& position_out) {
  point.valid = false;
  point.saturated = false;
  point.peak_height = 0.0f;
  point.width_px = 0.0f;
  point.background = 0.0f;
  position_out = 0.0f;

  chunk_maxima(line, n, maxima);
  const int chunks = (n + kChunk - 1) / kChunk;
  const int peak_value = *std::max_element(maxima, maxima + chunks);
  int peak = find_in_chunks(line, maxima, 0, n, peak_value);
  if (peak_value >= p.saturation_level) {
    // A clipped top: the plateau's middle is the starting point.
    int end = peak;
    while (end + 1 < n && line[end + 1] >= p.saturation_level) ++end;
    peak = (peak + end) / 2;
    point.saturated = true;
  }
  float bg_offset = 0.0f, bg_slope = 0.0f;
  local_background(line, n, peak, p, bg_offset, bg_slope);
  const float height = static_cast<float>(peak_value) - bg_offset;
  point.background = bg_offset;
  if (height < p.min_peak_height) {
    point.rejection = StripeRejection::kTooDim;
    return;
  }

  // The strongest competitor outside the stripe's own window and background samples.
  const int exclusion = p.window + p.background_samples;
  const int left_end = std::max(0, peak - exclusion), right_begin = std::min(n, peak + exclusion + 1);
  const int left_value = range_max(line, maxima, 0, left_end);
  const int right_value = range_max(line, maxima, right_begin, n);
  const int second_value = std::max(left_value, right_value);
  if (static_cast<float>(second_value) - bg_offset >= std::max(p.min_peak_height, p.double_peak_ratio * height)) {
    const int second = left_value >= right_value ? find_in_chunks(line, maxima, 0, left_end, left_value)
                                                 : find_in_chunks(line, maxima, right_begin, n, right_value);
    float second_offset = 0.0f, second_slope = 0.0f;
    local_background(line, n, second, p, second_offset, second_slope);
    const float second_height = static_cast<float>(second_value) - second_offset;
    if (second_height >= p.min_peak_height && second_height >= p.double_peak_ratio * height) {
      point.rejection = StripeRejection::kDoublePeak;
      return;
    }
  }

  // Centre of gravity over the window, background removed.
  float weight_sum = 0.0f, moment = 0.0f;
  const int cog_first = std::max(0, peak - p.window), cog_last = std::min(n - 1, peak + p.window);
#pragma omp simd reduction(+ : weight_sum, moment)
  for (int i = cog_first; i <= cog_last; ++i) {
    const float x = static_cast<float>(i - peak);
    const float value = std::max(0.0f, static_cast<float>(line[i]) - (bg_offset + bg_slope * x));
    weight_sum += value;
    moment += value * x;
  }
  const double centre_of_gravity = peak + (weight_sum > 0.0f ? moment / weight_sum : 0.0f);

  // Gaussian refinement, on a window centred on the centre of gravity, then once more on its own result
  // (a window that is symmetric about the peak removes the truncation bias).
  const float floor_value = std::max(1.0f, p.fit_floor_fraction * height);
  double position = centre_of_gravity, amplitude = 0.0, sigma = 0.0;
  int centre = static_cast<int>(std::lround(centre_of_gravity));
  for (int pass = 0; pass < 2; ++pass) {
    const float centre_bg = bg_offset + bg_slope * static_cast<float>(centre - peak);
    if (!gaussian_fit(line, n, centre, centre_bg, bg_slope, floor_value, height, p, position, amplitude, sigma)) {
      point.rejection = StripeRejection::kFitFailed;
      return;
    }
    const int next = static_cast<int>(std::lround(position));
    if (next == centre) break;
    centre = next;
  }
  const float fwhm = static_cast<float>(2.3548200450309493 * sigma);
  point.peak_height = static_cast<float>(amplitude);
  point.width_px = fwhm;
  position_out = static_cast<float>(position);
  if (fwhm < p.min_width_px || fwhm > p.max_width_px) {
    point.rejection = StripeRejection::kBadWidth;
    return;
  }
  point.valid = true;
  point.rejection = StripeRejection::kNone;
}

template <typename Pixel>
void extract_lines(const std::uint8_t* origin, std::ptrdiff_t stride_bytes, int lines, int length,
                   int first_line, int first_position, bool per_row, const LineParameters& p,
                   std::vector<int>& maxima, std::vector<StripePoint>& points) {
  maxima.resize(static_cast<size_t>(length / kChunk + 1));
  for (int l = 0; l < lines; ++l) {
    const Pixel* line = reinterpret_cast<const Pixel*>(origin + l * stride_bytes);
    StripePoint& point = points[static_cast<size_t>(l)];
    float position = 0.0f;
    extract_line(line, length, p, maxima.data(), point, position);
    const float along = static_cast<float>(first_position) + position;
    const float across = static_cast<float>(first_line + l);
    point.u_px = per_row ? along : across;
    point.v_px = per_row ? across : along;
  }
}

template <typename Pixel>
void transpose(const ImageView& image, const StripeRoi& roi, std::vector<std::uint8_t>& buffer) {
  buffer.resize(static_cast<size_t>(roi.width_px) * roi.height_px * sizeof(Pixel));
  Pixel* out = reinterpret_cast<Pixel*>(buffer.data());
  for (int y = 0; y < roi.height_px; ++y) {
    const Pixel* row = image.row<Pixel>(roi.y_px + y) + roi.x_px;
    for (int x = 0; x < roi.width_px; ++x) out[static_cast<size_t>(x) * roi.height_px + y] = row[x];
  }
}

}  // namespace

const char* to_string(StripeRejection rejection) {
  switch (rejection) {
    case StripeRejection::kNone: return "none";
    case StripeRejection::kTooDim: return "too_dim";
    case StripeRejection::kDoublePeak: return "double_peak";
    case StripeRejection::kBadWidth: return "bad_width";
    case StripeRejection::kFitFailed: return "fit_failed";
  }
  return "unknown";
}

void StripeExtractorOptions::Check() const {
  if (roi.x_px < 0 || roi.y_px < 0 || roi.width_px < 0 || roi.height_px < 0) {
    throw std::invalid_argument("stripe options: ROI offsets and sizes must be >= 0");
  }
  if (window_half_width_px < 2 || window_half_width_px > 64) {
    throw std::invalid_argument("stripe options: window_half_width_px must be in [2, 64]");
  }
  if (background_samples < 1 || background_samples > 64) {
    throw std::invalid_argument("stripe options: background_samples must be in [1, 64]");
  }
  if (!(min_peak_height > 0.0) || !(double_peak_ratio > 0.0) || !(min_width_px >= 0.0) ||
      !(max_width_px > min_width_px) || !(fit_floor_fraction >= 0.0 && fit_floor_fraction < 1.0) ||
      saturation_level < 0 || !(mono16_scale > 0.0)) {
    throw std::invalid_argument(
        "stripe options: min_peak_height, double_peak_ratio, mono16_scale > 0; 0 <= min_width_px < max_width_px; "
        "0 <= fit_floor_fraction < 1; saturation_level >= 0");
  }
}

StripeExtractor::StripeExtractor(const StripeExtractorOptions& options) : options_(options) { options_.Check(); }

void StripeExtractor::extract(const ImageView& image, std::vector<StripePoint>& points) {
  image.Check();
  StripeRoi roi = options_.roi;
  if (roi.width_px == 0) roi.width_px = image.width_px - roi.x_px;
  if (roi.height_px == 0) roi.height_px = image.height_px - roi.y_px;
  if (roi.width_px <= 0 || roi.height_px <= 0 || roi.x_px + roi.width_px > image.width_px ||
      roi.y_px + roi.height_px > image.height_px) {
    throw std::invalid_argument("stripe extraction: the ROI is not inside the image");
  }
  const bool mono8 = image.format == PixelFormat::kMono8;
  const double scale = mono8 ? 1.0 : options_.mono16_scale;
  LineParameters p;
  p.window = options_.window_half_width_px;
  p.background_samples = options_.background_samples;
  p.min_peak_height = static_cast<float>(options_.min_peak_height * scale);
  p.double_peak_ratio = static_cast<float>(options_.double_peak_ratio);
  p.min_width_px = static_cast<float>(options_.min_width_px);
  p.max_width_px = static_cast<float>(options_.max_width_px);
  p.fit_floor_fraction = static_cast<float>(options_.fit_floor_fraction);
  p.saturation_level = options_.saturation_level > 0 ? options_.saturation_level : (mono8 ? 255 : 65535);

  const bool per_row = options_.scan == StripeScan::kPerRow;
  const int lines = per_row ? roi.height_px : roi.width_px;
  points.resize(static_cast<size_t>(lines));
  const int bytes = image.bytes_per_pixel();
  if (per_row) {
    const std::uint8_t* origin = image.data + roi.y_px * image.stride_bytes + roi.x_px * bytes;
    if (mono8) {
      extract_lines<std::uint8_t>(origin, image.stride_bytes, lines, roi.width_px, roi.y_px, roi.x_px, true, p, chunk_maxima_, points);
    } else {
      extract_lines<std::uint16_t>(origin, image.stride_bytes, lines, roi.width_px, roi.y_px, roi.x_px, true, p, chunk_maxima_, points);
    }
  } else {
    // Columns are strided in memory: transpose the ROI once so every line is contiguous.
    const std::ptrdiff_t stride = static_cast<std::ptrdiff_t>(roi.height_px) * bytes;
    if (mono8) {
      transpose<std::uint8_t>(image, roi, transposed_);
      extract_lines<std::uint8_t>(transposed_.data(), stride, lines, roi.height_px, roi.x_px, roi.y_px, false, p, chunk_maxima_, points);
    } else {
      transpose<std::uint16_t>(image, roi, transposed_);
      extract_lines<std::uint16_t>(transposed_.data(), stride, lines, roi.height_px, roi.x_px, roi.y_px, false, p, chunk_maxima_, points);
    }
  }
}

}  // namespace scancell::optics
