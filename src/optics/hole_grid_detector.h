#pragma once
// The paper's calibration block (section 4.1): a grid of holes at a fixed pitch. Holes are found by
// thresholding (Otsu unless a level is given) and connected components; each centre is the grey-level
// weighted centroid of its blob (less pixel-locked than the paper's binary centroid). Holes cut by the
// image border, and blobs whose area is far from the median, are dropped. Ids come from grid position:
// the two grid steps are measured from nearest-neighbour vectors, the hole nearest an anchor pixel gets
// the anchor id, and ids spread by unit steps from neighbour to neighbour, so a border that cuts off rows
// or columns does not shift them. Ids are stable across stage positions as long as the anchor hole stays
// nearest the anchor pixel (true for a stage that moves along the optical axis, where the grid scales
// about a point near the principal point).

#include <Eigen/Core>
#include <vector>

#include "optics/image_view.h"

namespace scancell::optics {

struct HoleGridDetectorOptions {
  bool dark_holes = true;  // holes darker than the block face (back-lit: false)
  int threshold = 0;       // grey level (of the 8-bit image); 0: Otsu's
  double min_area_px = 12.0;
  double max_area_px = 1.0e5;
  // Blobs with an area outside [1/ratio, ratio] times the median are not holes (or partly hidden ones).
  double area_ratio = 1.6;
  // The image directions (u right, v down) in which the block's +X (columns) and +Y (rows) axes appear;
  // only the rough direction matters (within ±40°).
  Eigen::Vector2d x_axis_in_image = Eigen::Vector2d(1.0, 0.0);
  Eigen::Vector2d y_axis_in_image = Eigen::Vector2d(0.0, 1.0);
  // The hole nearest this pixel gets (anchor_column, anchor_row); negative: the image centre.
  Eigen::Vector2d anchor_pixel = Eigen::Vector2d(-1.0, -1.0);
  int anchor_column = 0;
  int anchor_row = 0;
  // Mono16 images are reduced to 8 bits by this right shift before thresholding.
  int mono16_shift = 8;
  void Check() const;  // throws std::invalid_argument
};

struct DetectedHole {
  int column = 0;
  int row = 0;
  Eigen::Vector2d centroid_px = Eigen::Vector2d::Zero();
  double area_px = 0.0;
};

struct HoleGridDetection {
  std::vector<DetectedHole> holes;  // with ids, sorted by (row, column)
  int blobs = 0;                    // connected components considered
  int rejected_border = 0;          // touching the image border (cut holes)
  int rejected_area = 0;
  int unassigned = 0;  // holes not reached by unit grid steps from the anchor, or id clashes
  int threshold = 0;   // the level used
  Eigen::Vector2d step_x_px = Eigen::Vector2d::Zero();  // one column in the image
  Eigen::Vector2d step_y_px = Eigen::Vector2d::Zero();  // one row
};

// Throws std::invalid_argument for a bad view or options, std::runtime_error when no grid is found.
HoleGridDetection detect_hole_grid(const ImageView& image, const HoleGridDetectorOptions& options = {});

}  // namespace scancell::optics
