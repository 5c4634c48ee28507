#pragma once
// Drawing helpers shared by the pictures (internal to src/report: includes OpenCV, so it is never
// included from a public header).

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "report/picture.h"

namespace scancell::report::drawing {

inline const cv::Scalar kInk{40, 40, 40};  // text and axes (BGR)
inline const cv::Scalar kGrid{215, 215, 215};
inline const cv::Scalar kBackground{255, 255, 255};

cv::Mat blank_canvas(int width_px, int height_px);

// PNG-encodes the canvas; throws std::runtime_error when OpenCV cannot.
Picture encode(const cv::Mat& canvas, std::vector<PicturePanel> panels);

cv::Rect rect_of(const PicturePanel& panel);

// The colour (BGR) for t in [0, 1] on OpenCV's Turbo map (clamped; NaN gives grey).
cv::Vec3b colour_for(double t);

// Text with its baseline at (x, y).
void put_text(cv::Mat& canvas, const std::string& text, int x_px, int y_px, double scale = 0.45,
              const cv::Scalar& colour = kInk, int thickness = 1);

// A light frame and the panel's title above its top-left corner.
void draw_panel_frame(cv::Mat& canvas, const PicturePanel& panel, const std::string& title);

// A vertical colour bar in `area` from lo (bottom) to hi (top), labelled with the values and the unit.
void draw_colour_bar(cv::Mat& canvas, const cv::Rect& area, double lo, double hi, const std::string& unit);

// A number with about `significant` digits, as a person reads it ("0.0213", "3293", "1.2e-05").
std::string format_number(double value, int significant = 3);

// A message in the middle of a panel that has nothing to show (so an empty panel says why it is empty).
void draw_empty_note(cv::Mat& canvas, const PicturePanel& panel, const std::string& note);

}  // namespace scancell::report::drawing
