#pragma once
// Realistic laser frames for the scan-pipeline benchmarks (issue 7): the default simulated cell (the
// analytic mould on the table at 0°), the scanner put over the mould by the simulator's own inverse
// kinematics and swept along a straight line, each frame rendered once by the simulator's renderer
// (simulators/stripe_renderer.h through World::render) into memory, with the true flange pose at its
// mid-exposure time. The true calibration (camera model, laser plane, flange_from_scanner, base_from_table)
// comes with the frames, so the pipeline turns them into real cell points.

#include <cstdint>
#include <memory>
#include <vector>

#include "optics/camera_model.h"
#include "optics/laser_plane.h"
#include "scan/cell_chain.h"
#include "scan/profile_pipeline.h"
#include "simulators/scene_config.h"

namespace scancell::simulators {
class World;
}

namespace scancell::bench {

struct MouldScanFrames {
  int width_px = 0;
  int height_px = 0;
  std::vector<std::vector<std::uint8_t>> pixels;      // one Mono8 frame each, rows packed
  std::vector<geometry::Isometry3> base_from_flange;  // the true pose at each frame's mid-exposure
  std::vector<double> mid_exposure_time_s;            // world time
  std::vector<std::size_t> stripe_rows;               // rows the renderer drew the stripe on, per frame
  std::unique_ptr<optics::CameraModel> camera;        // the simulator's true camera
  optics::LaserPlane laser_plane;
  scan::CellCalibration calibration;  // true flange_from_scanner and base_from_table

  std::size_t bytes() const;
  double mean_stripe_rows() const;
  // Frame i % frame_count() as a pipeline frame (its pixels copied, as a driver hands over a new buffer),
  // with its true flange pose; its time is `time_s` (monotonic over a long run that cycles the frames).
  scan::PipelineFrame pipeline_frame(std::size_t i, double time_s) const;
  std::size_t frame_count() const { return pixels.size(); }
};

// The default scene with the robot starting where the scanner looks at a point of the mould's top (table at
// 0°), found by the simulator's own inverse kinematics. Throws std::runtime_error when none is reachable.
simulators::SceneConfig scene_with_scanner_over_mould();

// The controller target `sweep_mm` (signed) from where the robot is at world time t, horizontally along the
// laser plane's normal: a pass across the stripe. Throws std::runtime_error for a horizontal laser plane.
geometry::Isometry3 sweep_target(simulators::World& world, double world_s, double sweep_mm);

// Renders `frame_count` frames over `sweep_mm` of a straight pass across the mould at table angle 0.
// Throws std::runtime_error when the simulator cannot put the scanner over the mould.
MouldScanFrames render_mould_scan_frames(int frame_count, double sweep_mm = 60.0);

}  // namespace scancell::bench
