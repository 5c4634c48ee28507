#include "mould_scan_frames.h"

#include <numeric>
#include <stdexcept>

#include "geometry/abb_pose.h"
#include "simulators/world.h"

namespace scancell::bench {

using simulators::World;
using simulators::WorldClock;

std::size_t MouldScanFrames::bytes() const {
  std::size_t total = 0;
  for (const auto& frame : pixels) total += frame.size();
  return total;
}

double MouldScanFrames::mean_stripe_rows() const {
  if (stripe_rows.empty()) return 0.0;
  return static_cast<double>(std::accumulate(stripe_rows.begin(), stripe_rows.end(), std::size_t{0})) /
         static_cast<double>(stripe_rows.size());
}

scan::PipelineFrame MouldScanFrames::pipeline_frame(std::size_t i, double time_s) const {
  const std::size_t k = i % pixels.size();
  scan::PipelineFrame frame;
  frame.pixels = pixels[k];
  frame.width_px = width_px;
  frame.height_px = height_px;
  frame.format = optics::PixelFormat::kMono8;
  frame.mid_exposure_time_s = time_s;
  frame.table_angle_rad = 0.0;
  frame.base_from_flange = base_from_flange[k];
  return frame;
}

simulators::SceneConfig scene_with_scanner_over_mould() {
  simulators::SceneConfig scene;
  // The scanner over a point of the mould's top, as the simulator's own bench does (BM_RenderCellFrame).
  Eigen::Vector3d on_mould;
  {
    WorldClock clock = WorldClock::manual();
    World probe(scene, clock);
    std::optional<std::size_t> mould;
    for (std::size_t i = 0; i < probe.object_count(); ++i) {
      if (probe.scene().objects[i].name == "mould") mould = i;
    }
    if (!mould) throw std::runtime_error("the default scene has no mould");
    const auto& surface = probe.scene().objects[*mould].surface;
    on_mould = probe.base_from_object(*mould, 0.0) * Eigen::Vector3d(-100, 20, surface.height(-100, 20));
    const auto joints = probe.joints_to_look_at(on_mould, 0.0, 0.0, 0.0);
    if (!joints) throw std::runtime_error("the simulator cannot put the scanner over the mould");
    scene.robot.home_joints_deg = *joints;  // start there: no joint move needed
  }
  return scene;
}

geometry::Isometry3 sweep_target(World& world, double world_s, double sweep_mm) {
  // A straight pass across the stripe: along the laser plane's normal, kept horizontal.
  const geometry::Isometry3 start = geometry::isometry_from_abb_pose(world.robot().sample(world_s).pose);
  Eigen::Vector3d across = world.base_from_scanner(world_s).linear() * world.scene().laser_plane.normal;
  across.z() = 0.0;
  if (across.norm() < 1e-6) throw std::runtime_error("the laser plane is horizontal: no sweep direction");
  geometry::Isometry3 end = start;
  end.translation() += across.normalized() * sweep_mm;
  return end;
}

MouldScanFrames render_mould_scan_frames(int frame_count, double sweep_mm) {
  if (frame_count < 1) throw std::invalid_argument("frame_count must be at least 1");
  const simulators::SceneConfig scene = scene_with_scanner_over_mould();
  WorldClock clock = WorldClock::manual();
  World world(scene, clock);
  const geometry::Isometry3 end = sweep_target(world, 0.0, sweep_mm);
  constexpr double kSpeedMmS = 50.0;
  if (world.robot().start_linear(end, kSpeedMmS, 1, 0.0) != 0) {
    throw std::runtime_error("the simulator refused the sweep over the mould");
  }
  const double end_s = world.robot().motion_end_s(0.0).value_or(sweep_mm / kSpeedMmS);

  MouldScanFrames frames;
  const auto& size = world.camera_model().image_size();
  frames.width_px = size.width_px;
  frames.height_px = size.height_px;
  frames.camera = world.camera_model().clone();
  frames.laser_plane = scene.laser_plane;
  frames.calibration.flange_from_scanner = scene.flange_from_scanner;
  frames.calibration.base_from_table = world.base_from_table(0.0);
  for (int k = 0; k < frame_count; ++k) {
    const double t = end_s * (k + 0.5) / frame_count;
    std::vector<std::uint8_t> image(static_cast<std::size_t>(size.width_px) * size.height_px);
    const auto stripe = world.render(t, simulators::FrameExposure{},
                                     simulators::ImageView{image.data(), size.width_px, size.height_px, 0, 0});
    frames.pixels.push_back(std::move(image));
    frames.stripe_rows.push_back(stripe.size());
    frames.base_from_flange.push_back(world.robot().true_base_from_flange(t));
    frames.mid_exposure_time_s.push_back(t);
  }
  return frames;
}

}  // namespace scancell::bench
