#include "drivers/clock_mapper.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace scancell::drivers {

void ClockMapperOptions::Check() const {
  if (!(window_s > 0.0)) throw std::invalid_argument("clock mapper: window_s must be > 0");
  if (!(bucket_s > 0.0 && bucket_s <= window_s)) {
    throw std::invalid_argument("clock mapper: bucket_s must be in (0, window_s]");
  }
  if (!(min_drift_span_s >= 0.0)) throw std::invalid_argument("clock mapper: min_drift_span_s must be >= 0");
  if (!(max_drift_ppm >= 0.0)) throw std::invalid_argument("clock mapper: max_drift_ppm must be >= 0");
  if (!(std::abs(nominal_drift) <= max_drift_ppm * 1e-6)) {
    throw std::invalid_argument("clock mapper: |nominal_drift| must be within max_drift_ppm");
  }
  if (!(max_backward_jump_s >= 0.0)) {
    throw std::invalid_argument("clock mapper: max_backward_jump_s must be >= 0");
  }
}

ClockMapper::ClockMapper(ClockMapperOptions options) : options_(options) {
  options_.Check();
  drift_ = options_.nominal_drift;
}

void ClockMapper::reset() {
  buckets_.clear();
  observed_ = false;
  observations_ = 0;
  offset_s_ = 0.0;
  drift_ = options_.nominal_drift;
  reference_device_time_s_ = 0.0;
  drift_estimated_ = false;
  estimated_drift_ = 0.0;
}

void ClockMapper::observe(double device_time_s, double host_receive_s) {
  if (!std::isfinite(device_time_s) || !std::isfinite(host_receive_s)) return;
  if (observed_ && device_time_s < last_device_time_s_ - options_.max_backward_jump_s) reset();
  const double difference_s = host_receive_s - device_time_s;
  const long index = static_cast<long>(std::floor(device_time_s / options_.bucket_s));
  auto same = std::find_if(buckets_.rbegin(), buckets_.rend(), [&](const Bucket& b) { return b.index == index; });
  if (same != buckets_.rend()) {
    if (difference_s < same->difference_s) *same = {device_time_s, difference_s, index};
  } else {
    // Keep the buckets sorted by index (a slightly late sample may belong to an earlier bucket).
    auto position = std::find_if(buckets_.begin(), buckets_.end(), [&](const Bucket& b) { return b.index > index; });
    buckets_.insert(position, Bucket{device_time_s, difference_s, index});
  }
  last_device_time_s_ = observed_ ? std::max(last_device_time_s_, device_time_s) : device_time_s;
  while (!buckets_.empty() && buckets_.front().device_time_s < last_device_time_s_ - options_.window_s) {
    buckets_.pop_front();
  }
  observed_ = true;
  ++observations_;
  refit();
}

void ClockMapper::refit() {
  // Without a new fit: the last estimated drift (the nominal one before the first), the offset the minimum
  // under it.
  const double drift = drift_estimated_ ? estimated_drift_ : options_.nominal_drift;
  const double reference_s = buckets_.back().device_time_s;
  double minimum_s = buckets_.front().difference_s - drift * (buckets_.front().device_time_s - reference_s);
  for (const Bucket& bucket : buckets_) {
    minimum_s = std::min(minimum_s, bucket.difference_s - drift * (bucket.device_time_s - reference_s));
  }
  const double span_s = buckets_.back().device_time_s - buckets_.front().device_time_s;
  offset_s_ = minimum_s;
  drift_ = drift;
  reference_device_time_s_ = reference_s;
  if (buckets_.size() < 3 || span_s < options_.min_drift_span_s) return;

  // Lower convex hull (Andrew's monotone chain) of the bucket minima, then the hull edge over the mean time.
  std::vector<const Bucket*> hull;
  double mean_time_s = 0.0;
  for (const Bucket& bucket : buckets_) {
    mean_time_s += bucket.device_time_s;
    auto below = [&](const Bucket* a, const Bucket* b) {
      const double cross = (b->device_time_s - a->device_time_s) * (bucket.difference_s - a->difference_s) -
                           (b->difference_s - a->difference_s) * (bucket.device_time_s - a->device_time_s);
      return cross <= 0.0;
    };
    while (hull.size() >= 2 && below(hull[hull.size() - 2], hull.back())) hull.pop_back();
    hull.push_back(&bucket);
  }
  mean_time_s /= static_cast<double>(buckets_.size());
  for (std::size_t i = 0; i + 1 < hull.size(); ++i) {
    if (hull[i + 1]->device_time_s < mean_time_s && i + 2 < hull.size()) continue;
    const double dt = hull[i + 1]->device_time_s - hull[i]->device_time_s;
    if (dt <= 0.0) return;
    const double slope = (hull[i + 1]->difference_s - hull[i]->difference_s) / dt;
    if (std::abs(slope) > options_.max_drift_ppm * 1e-6) return;
    drift_ = slope;
    offset_s_ = hull[i]->difference_s;
    reference_device_time_s_ = hull[i]->device_time_s;
    drift_estimated_ = true;
    estimated_drift_ = slope;
    return;
  }
}

std::optional<double> ClockMapper::host_time(double device_time_s) const {
  if (!observed_) return std::nullopt;
  return device_time_s + offset_s_ + drift_ * (device_time_s - reference_device_time_s_);
}

double ClockMapper::host_time_or_throw(double device_time_s) const {
  if (!observed_) throw std::logic_error("clock mapper: no observation yet");
  return *host_time(device_time_s);
}

}  // namespace scancell::drivers
