#include "geometry/pose_interpolation.h"

#include <algorithm>

namespace scancell::geometry {

Isometry3 interpolate_pose(const Isometry3& from, const Isometry3& to, double fraction) {
  const Quaternion q_from(from.linear());
  const Quaternion q_to(to.linear());
  // Eigen's slerp takes the shorter arc; it is well defined for fractions in [0, 1].
  const Quaternion rotation = q_from.slerp(std::clamp(fraction, 0.0, 1.0), q_to);
  const Vector3 translation = from.translation() + fraction * (to.translation() - from.translation());
  return make_isometry(rotation, translation);
}

std::optional<Isometry3> interpolate_pose_at(const std::vector<TimedPose>& samples, double time_s, double max_gap_s) {
  if (samples.empty() || time_s < samples.front().time_s || time_s > samples.back().time_s) {
    return std::nullopt;
  }
  const auto after = std::lower_bound(samples.begin(), samples.end(), time_s,
                                      [](const TimedPose& sample, double t) { return sample.time_s < t; });
  if (after->time_s == time_s) return after->base_from_flange;
  const auto before = std::prev(after);
  const double span_s = after->time_s - before->time_s;
  if (span_s > max_gap_s) return std::nullopt;
  return interpolate_pose(before->base_from_flange, after->base_from_flange, (time_s - before->time_s) / span_s);
}

}  // namespace scancell::geometry
