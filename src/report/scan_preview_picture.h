#pragma once
// A scan preview (issue 8): the cloud rendered from three orthographic views (top, front, side) as splats
// into a z-buffer, coloured by height, or by the distance to the true surface when the caller knows it
// (simulation). Hand-written rather than through a 3D viewer: the daemon is headless and a z-buffer of
// splats is a few dozen lines.

#include <string>
#include <vector>

#include "geometry/rigid_transform.h"
#include "report/picture.h"

namespace scancell::report {

struct ScanPreviewData {
  std::string title;  // "scan, job 14"
  std::vector<std::string> summary_lines;
  std::vector<geometry::Vector3> points_mm;
  // Per point, the distance to the true surface (mm), same order as points_mm; empty: colour by height.
  std::vector<double> distance_to_truth_mm;
  std::string frame = "base";  // the cloud's frame, for the axis labels
  // At most this many points are drawn (evenly thinned, so a preview of millions of points stays fast).
  std::size_t max_points = 400000;
};

// Panels "top view" (looking down −z), "front view" (looking along +y) and "side view" (looking along −x), each
// scaled to fit its panel.
// Throws std::invalid_argument when distance_to_truth_mm is given with a different length than the points.
Picture render_scan_preview(const ScanPreviewData& data);

}  // namespace scancell::report
