#include "optics/stripe_extractor.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <type_traits>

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
[[gnu::always_inline]] inline void local_background(const Pixel* line, int n, int centre, const LineParameters& p, float& offset, float& slope) {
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

// Line maxima by chunks of kChunk pixels: one pass over the line keeping, per chunk, the lane-wise maximum
// of its 16-byte vectors (GCC vector extensions, so it is portable and needs no -march: SSE2 pmaxub on
// x86-64), without reducing each chunk to a scalar. The line's maximum, its position and the strongest
// competitor outside any window then come from these few chunk vectors plus at most two partial chunks,
// read again from L1 (the previous version reduced every chunk to an int; a plain scalar search for the
// maximum's position cost half the time per line).
constexpr int kChunk = 64;

template <typename Pixel>
struct LineVectors {
  typedef Pixel Vector __attribute__((vector_size(16)));
  typedef std::uint64_t Words __attribute__((vector_size(16)));
  typedef std::make_signed_t<Pixel> LaneIndex;
  typedef LaneIndex Lanes __attribute__((vector_size(16)));
  static constexpr int kLanes = 16 / static_cast<int>(sizeof(Pixel));
  static constexpr int kPerChunk = kChunk / kLanes;

  static Vector load(const Pixel* pixels) {
    Vector v;
    std::memcpy(&v, pixels, sizeof v);  // unaligned load
    return v;
  }
  // Chunk vectors live in a byte buffer (memcpy in and out: no alignment or aliasing assumptions).
  static Vector chunk(const std::uint8_t* chunks, int c) {
    Vector v;
    std::memcpy(&v, chunks + c * sizeof(Vector), sizeof v);
    return v;
  }
  static void store_chunk(std::uint8_t* chunks, int c, Vector v) { std::memcpy(chunks + c * sizeof(Vector), &v, sizeof v); }
  static Vector splat(Pixel value) { return Vector{} + value; }
  static Vector max(Vector a, Vector b) { return a > b ? a : b; }
  static int reduce(Vector v) {
    Pixel best = 0;
    for (int i = 0; i < kLanes; ++i) best = std::max(best, static_cast<Pixel>(v[i]));
    return best;
  }
  static bool any(Vector mask) {
    const Words words = reinterpret_cast<Words>(mask);
    return (words[0] | words[1]) != 0;
  }
  // `v` with its lanes [first, end) zeroed (clipped to the vector).
  static Vector outside(Vector v, int first, int end) {
    Lanes index{};
    for (int i = 0; i < kLanes; ++i) index[i] = static_cast<LaneIndex>(i);
    const auto lo = static_cast<LaneIndex>(std::clamp(first, 0, kLanes));
    const auto hi = static_cast<LaneIndex>(std::clamp(end, 0, kLanes));
    return v & ~reinterpret_cast<Vector>((index >= lo) & (index < hi));
  }
  // Whether some lane of `v` is >= value.
  static bool reaches(Vector v, int value) {
    return any(reinterpret_cast<Vector>(max(v, splat(static_cast<Pixel>(value))) == v));
  }
  // Lane-wise maximum of line[first, last) by whole vectors, the remainder (< kLanes pixels) into `tail`.
  static Vector partial(const Pixel* line, int first, int last, int& tail) {
    Vector best{};
    int i = first;
    for (; i + kLanes <= last; i += kLanes) best = max(best, load(line + i));
    for (; i < last; ++i) tail = std::max(tail, static_cast<int>(line[i]));
    return best;
  }
};

// Fills `chunks` (one 16-byte vector per whole chunk; the line's end past the last whole chunk goes into
// one more entry) and returns the line's maximum.
template <typename Pixel>
int chunk_maxima(const Pixel* line, int n, std::uint8_t* chunks) {
  using V = LineVectors<Pixel>;
  const int full = n / kChunk;
  typename V::Vector line_max{};
  for (int c = 0; c < full; ++c) {
    const Pixel* chunk = line + c * kChunk;
    typename V::Vector best = V::load(chunk);
    for (int k = 1; k < V::kPerChunk; ++k) best = V::max(best, V::load(chunk + k * V::kLanes));
    V::store_chunk(chunks, c, best);
    line_max = V::max(line_max, best);
  }
  if (full * kChunk < n) {
    int tail = 0;
    const typename V::Vector rest = V::partial(line, full * kChunk, n, tail);
    const typename V::Vector last = V::max(rest, V::splat(static_cast<Pixel>(tail)));
    V::store_chunk(chunks, full, last);
    line_max = V::max(line_max, last);
  }
  return V::reduce(line_max);
}

template <typename Pixel>
int find_value(const Pixel* line, int first, int last, int value) {
  using V = LineVectors<Pixel>;
  int i = first;
  for (; i + V::kLanes <= last; i += V::kLanes) {
    // Whole vectors first: one compare per 16 bytes, then the lanes of the one that holds the value.
    const typename V::Vector hit = reinterpret_cast<typename V::Vector>(V::load(line + i) == V::splat(static_cast<Pixel>(value)));
    if (V::any(hit)) break;
  }
  for (; i < last; ++i) {
    if (line[i] == value) return i;
  }
  return -1;
}

// Maximum of the line outside [zone_first, zone_end): the chunks clear of the zone from their vectors, the
// (at most few) whole chunks it overlaps by masked vectors, a partial last chunk it overlaps pixel by pixel.
template <typename Pixel>
int max_outside(const Pixel* line, int n, const std::uint8_t* chunks, int zone_first, int zone_end) {
  using V = LineVectors<Pixel>;
  const int full = n / kChunk;
  typename V::Vector best{};
  for (int c = 0; c < full; ++c) {
    const int begin = c * kChunk;
    if (begin + kChunk <= zone_first || begin >= zone_end) {
      best = V::max(best, V::chunk(chunks, c));
      continue;
    }
    for (int k = 0; k < V::kPerChunk; ++k) {
      const int base = begin + k * V::kLanes;
      best = V::max(best, V::outside(V::load(line + base), zone_first - base, zone_end - base));
    }
  }
  int tail = 0;
  if (full * kChunk < n) {
    if (n <= zone_first || full * kChunk >= zone_end) {
      best = V::max(best, V::chunk(chunks, full));
    } else {
      for (int i = full * kChunk; i < n; ++i) {
        if (i < zone_first || i >= zone_end) tail = std::max(tail, static_cast<int>(line[i]));
      }
    }
  }
  return std::max(V::reduce(best), tail);
}

// First position of `value` in line[first, last), searching only chunks that reach it.
template <typename Pixel>
int find_in_chunks(const Pixel* line, const std::uint8_t* chunks, int first, int last, int value) {
  for (int i = first; i < last;) {
    const int c = i / kChunk;
    const int chunk_end = std::min(last, (c + 1) * kChunk);
    if (LineVectors<Pixel>::reaches(LineVectors<Pixel>::chunk(chunks, c), value)) {
      const int found = find_value(line, i, chunk_end, value);
      if (found >= 0) return found;
    }
    i = chunk_end;
  }
  return -1;
}

// Nearest integer (half up), inline: std::lround is a libm call, 4 % of the time per frame.
inline int round_to_int(double x) {
  const double shifted = x + 0.5;
  const int truncated = static_cast<int>(shifted);
  return shifted < truncated ? truncated - 1 : truncated;
}

// The weighted log-parabola ln I ≈ a + b x + c x² from its normal equations (the moments of the fit
// window); the Gaussian's centre is at −b / 2c, σ² = −1 / 2c.
inline bool solve_log_parabola(float s0, float s1, float s2, float s3, float s4, float t0, float t1, float t2,
                               int centre, const LineParameters& p, double& position, double& amplitude,
                               double& sigma) {
  // Solve [s0 s1 s2; s1 s2 s3; s2 s3 s4] [a b c]ᵀ = [t0 t1 t2]ᵀ by Cramer's rule (3x3, symmetric).
  const double m00 = double(s2) * s4 - double(s3) * s3, m01 = double(s1) * s4 - double(s2) * s3,
               m02 = double(s1) * s3 - double(s2) * s2;
  const double determinant = s0 * m00 - s1 * m01 + s2 * m02;
  if (!(std::abs(determinant) > 1e-9 * double(s0) * s0 * s0)) return false;
  const double inverse_determinant = 1.0 / determinant;
  const double a = (t0 * m00 - s1 * (double(t1) * s4 - double(s3) * t2) + s2 * (double(t1) * s3 - double(s2) * t2)) * inverse_determinant;
  const double b = (s0 * (double(t1) * s4 - double(s3) * t2) - t0 * m01 + s2 * (double(s1) * t2 - double(t1) * s2)) * inverse_determinant;
  const double c = (s0 * (double(s2) * t2 - double(s3) * t1) - s1 * (double(s1) * t2 - double(s2) * t1) + t0 * m02) * inverse_determinant;
  if (!(c < 0.0)) return false;
  const double inverse_2c = 0.5 / c;
  const double offset = -b * inverse_2c;
  if (!(std::abs(offset) <= 0.5 * p.window)) return false;
  position = centre + offset;
  sigma = std::sqrt(-inverse_2c);
  // The amplitude is reported, not used for the position: float exp is plenty.
  amplitude = std::exp(static_cast<float>(a + b * offset * 0.5));
  return true;
}

// Four float lanes (GCC vector extensions: SSE on x86-64, NEON on ARM, no -march needed). The centre of
// gravity and the fit are written with them explicitly: in the auto-vectorised form of the same loops the
// profile still showed scalar fast_log code on the hot path, and the window work was then over half the
// time per frame.
typedef float Float4 __attribute__((vector_size(16)));
typedef std::int32_t Int4 __attribute__((vector_size(16)));

// fast_log on four lanes, the same bit manipulation and series.
inline Float4 fast_log(Float4 v) {
  const Int4 shifted = reinterpret_cast<Int4>(v) + (0x3504F3 - 0x3F800000);
  const Int4 exponent = shifted >> 23;
  const Int4 mantissa_bits = (shifted & 0x7FFFFF) + (0x3F800000 - 0x3504F3);
  const Float4 m = reinterpret_cast<Float4>(mantissa_bits);
  const Float4 t = (m - 1.0f) / (m + 1.0f), t2 = t * t;
  const Float4 series = 2.0f * t * (1.0f + t2 * (1.0f / 3 + t2 * (1.0f / 5 + t2 * (1.0f / 7 + t2 * (1.0f / 9)))));
  return __builtin_convertvector(exponent, Float4) * 0.69314718f + series;
}

// line[begin, begin + 4) as floats, lanes from `remaining` on (the window's end) or past the line's end 0.
template <typename Pixel>
inline Float4 window_block(const Pixel* line, int begin, int remaining, int n) {
  typedef Pixel Pixel4 __attribute__((vector_size(4 * sizeof(Pixel))));
  if (begin + 4 <= n) {
    Pixel4 pixels;
    std::memcpy(&pixels, line + begin, sizeof pixels);
    const Int4 lane_index = {0, 1, 2, 3};
    const Float4 raw = __builtin_convertvector(pixels, Float4);
    return reinterpret_cast<Float4>(reinterpret_cast<Int4>(raw) & (lane_index < remaining));
  }
  Float4 raw{};
  for (int k = 0; k < std::min(remaining, n - begin); ++k) raw[k] = static_cast<float>(line[begin + k]);
  return raw;
}

inline float lane_sum(Float4 v) { return (v[0] + v[1]) + (v[2] + v[3]); }

// Weighted least-squares parabola through ln(I − background) over [centre − window, centre + window],
// weights ((I − background)/height)², saturated and sub-floor pixels left out (weight 0). The window is
// processed branch-free, four lanes at a time; the 3x3 solve is in double. On success sets the sub-pixel
// position, the amplitude and the Gaussian σ.
template <typename Pixel>
bool gaussian_fit(const Pixel* line, int n, int centre, float bg_offset, float bg_slope, float floor_value,
                  float height, const LineParameters& p, double& position, double& amplitude, double& sigma) {
  const int first = std::max(0, centre - p.window), last = std::min(n - 1, centre + p.window);
  const int count = last - first + 1;
  const int blocks = (count + 3) / 4;
  const float inverse_height = 1.0f / height;
  const float saturation = static_cast<float>(p.saturation_level);
  const Float4 lane_offset = {0.0f, 1.0f, 2.0f, 3.0f};
  const Int4 lane_index = {0, 1, 2, 3};
  Float4 s0{}, s1{}, s2{}, s3{}, s4{}, t0{}, t1{}, t2{};
  Int4 used{};
  for (int b = 0; b < blocks; ++b) {
    const int i = 4 * b;  // index in the window
    const Float4 raw = window_block(line, first + i, count - i, n);
    const Float4 x = lane_offset + static_cast<float>(first + i - centre);
    const Float4 value = raw - (bg_offset + bg_slope * x);
    const Int4 use = (lane_index + i < count) & (value >= floor_value) & (raw < saturation);
    const Float4 relative = value * inverse_height;
    const Float4 w = reinterpret_cast<Float4>(reinterpret_cast<Int4>(relative * relative) & use);
    const Float4 l = fast_log(value > 1.0f ? value : Float4{} + 1.0f);
    const Float4 x2 = x * x, wl = w * l;
    s0 += w;
    s1 += w * x;
    s2 += w * x2;
    s3 += w * x2 * x;
    s4 += w * x2 * x2;
    t0 += wl;
    t1 += wl * x;
    t2 += wl * x2;
    used -= use;  // lanes in use are -1
  }
  if (used[0] + used[1] + used[2] + used[3] < 3) return false;
  return solve_log_parabola(lane_sum(s0), lane_sum(s1), lane_sum(s2), lane_sum(s3), lane_sum(s4), lane_sum(t0),
                            lane_sum(t1), lane_sum(t2), centre, p, position, amplitude, sigma);
}

template <typename Pixel>
void extract_line(const Pixel* line, int n, const LineParameters& p, std::uint8_t* maxima, StripePoint& point,
                  float& position_out) {
  point.valid = false;
  point.saturated = false;
  point.peak_height = 0.0f;
  point.width_px = 0.0f;
  point.background = 0.0f;
  position_out = 0.0f;

  const int peak_value = chunk_maxima(line, n, maxima);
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
  const int second_value = max_outside(line, n, maxima, left_end, right_begin);
  if (static_cast<float>(second_value) - bg_offset >= std::max(p.min_peak_height, p.double_peak_ratio * height)) {
    int second = find_in_chunks(line, maxima, 0, left_end, second_value);
    if (second < 0) second = find_in_chunks(line, maxima, right_begin, n, second_value);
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
  {
    const int first = std::max(0, peak - p.window), last = std::min(n - 1, peak + p.window);
    const int count = last - first + 1;
    const Float4 lane_offset = {0.0f, 1.0f, 2.0f, 3.0f};
    Float4 weights{}, moments{};
    for (int i = 0; i < count; i += 4) {
      const Float4 raw = window_block(line, first + i, count - i, n);
      const Float4 x = lane_offset + static_cast<float>(first + i - peak);
      const Float4 value = raw - (bg_offset + bg_slope * x);
      const Float4 positive = reinterpret_cast<Float4>(reinterpret_cast<Int4>(value) & (value > 0.0f));
      weights += positive;
      moments += positive * x;
    }
    weight_sum = lane_sum(weights);
    moment = lane_sum(moments);
  }
  const double centre_of_gravity = peak + (weight_sum > 0.0f ? moment / weight_sum : 0.0f);

  // Gaussian refinement, on a window centred on the centre of gravity, then once more on its own result
  // (a window that is symmetric about the peak removes the truncation bias).
  const float floor_value = std::max(1.0f, p.fit_floor_fraction * height);
  double position = centre_of_gravity, amplitude = 0.0, sigma = 0.0;
  int centre = round_to_int(centre_of_gravity);
  for (int pass = 0; pass < 2; ++pass) {
    const float centre_bg = bg_offset + bg_slope * static_cast<float>(centre - peak);
    if (!gaussian_fit(line, n, centre, centre_bg, bg_slope, floor_value, height, p, position, amplitude, sigma)) {
      point.rejection = StripeRejection::kFitFailed;
      return;
    }
    const int next = round_to_int(position);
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
                   std::vector<std::uint8_t>& maxima, std::vector<StripePoint>& points) {
  maxima.resize(static_cast<size_t>(length / kChunk + 1) * 16);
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
