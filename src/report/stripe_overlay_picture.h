#pragma once
// A camera frame with the detected laser stripe drawn on it (issue 8): the valid sub-pixel stripe points in
// green, and a red tick at the start of every line where the extractor found a peak but rejected it (double
// peak, bad width, failed fit), so a person sees at a glance whether the stripe is found where it is and
// where it is lost. Lines rejected as too dim (no stripe there) are left unmarked.

#include <string>
#include <vector>

#include "optics/image_view.h"
#include "optics/stripe_extractor.h"
#include "report/picture.h"

namespace scancell::report {

struct StripeOverlayData {
  std::string title;  // drawn in a band above the frame, e.g. "job 12, frame 340"
  optics::ImageView image;
  std::vector<optics::StripePoint> stripe;                // as StripeExtractor::extract gives it, one per line
  optics::StripeScan scan = optics::StripeScan::kPerRow;  // the extractor's: which way its lines run
  // Mono16 to 8-bit display: value / the scale of the data's bit depth as the extractor detects it
  // (optics::detect_mono16_depth: 12-bit data in the low bits / 16, in the high bits / 256), so a frame of
  // 12-bit data shows as it is and not nearly black; with detect_mono16_depth off, value / mono16_scale.
  bool detect_mono16_depth = true;
  double mono16_scale = 256.0;
};

// The frame (grey) under a title band of 60 px; panel "frame" is where the image is, 1:1 in pixels, panel
// "rejected" the 6 px strip left of (per row) or above (per column) it with the red ticks.
// Throws std::invalid_argument for an invalid image view.
Picture render_stripe_overlay(const StripeOverlayData& data);

// The same frame for a live view (the console's camera panel): no title band, scaled down (area
// averaging) to at most `max_width_px` x `max_height_px` and never up, the valid stripe points as green
// dots, so a preview stays a few tens of kB whatever the sensor. Panel "frame" is the whole picture.
// Throws std::invalid_argument for an invalid image view or a maximum below 16 px.
Picture render_stripe_preview(const StripeOverlayData& data, int max_width_px, int max_height_px);

}  // namespace scancell::report
