#pragma once
// The calibration report as one picture (issue 8): a histogram of the residuals, the RMS residual per pose
// (or per image), the stripe residuals over the image area, and the 1σ uncertainty of each parameter as a
// labelled table with bars. The caller computes the numbers (src/jobs has one builder per calibration
// kind); this only draws them.

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "report/picture.h"

namespace scancell::report {

struct PoseResidual {
  std::string label;  // e.g. "12" or "stage 6.0 mm"
  double rms = 0.0;   // in CalibrationReportData::residual_unit
};

// A residual at a place in the image: where the stripe point (or hole) was seen.
struct ImageResidual {
  double u_px = 0.0, v_px = 0.0;
  double residual = 0.0;  // in CalibrationReportData::image_residual_unit, signed or not
};

struct ParameterUncertainty {
  std::string name;  // "tx", "fx", "axis tilt", …
  double value = 0.0;
  double sigma = std::numeric_limits<double>::quiet_NaN();  // 1σ; NaN: not estimated (drawn as "not estimated")
  std::string unit;                                         // "mm", "deg", "px"
};

struct CalibrationReportData {
  std::string title;                       // "TCP calibration, job 12"
  std::vector<std::string> summary_lines;  // a few lines under the title
  std::vector<double> residuals;           // one per point, for the histogram
  std::string residual_unit = "mm";
  std::vector<PoseResidual> per_pose;
  std::string per_pose_title = "RMS residual per pose";
  std::vector<ImageResidual> image_residuals;
  std::string image_residual_unit = "mm";
  std::string image_residual_title = "stripe residuals over the image";
  int image_width_px = 0, image_height_px = 0;  // the camera's image, for the residual map
  std::vector<ParameterUncertainty> parameters;
  std::string parameter_note;  // e.g. why some sigmas are not estimated
};

// Panels: "histogram", "per pose", "image residuals", "parameters". A panel without data says so in the
// picture. Throws std::invalid_argument on non-finite residuals.
Picture render_calibration_report(const CalibrationReportData& data);

}  // namespace scancell::report
