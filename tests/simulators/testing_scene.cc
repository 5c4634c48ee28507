#include "testing_scene.h"

#include <algorithm>
#include <stdexcept>

namespace scancell::simulators::testing {

SceneConfig quiet_scene() {
  SceneConfig scene;
  scene.robot.repeatability_mm = 0.0;
  scene.robot.repeatability_deg = 0.0;
  scene.robot.kinematic_error = false;
  scene.stripe = StripeOptions::noiseless();
  return scene;
}

std::size_t object_index(const SceneConfig& scene, const std::string& name) {
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    if (scene.objects[i].name == name) return i;
  }
  throw std::invalid_argument("no object " + name);
}

bool move_scanner_to_look_at(World& world, WorldClock& clock, const Eigen::Vector3d& point, double offset_mm) {
  // A little deeper than the field's middle, so the lit part of a ball lies in the depth of field.
  const auto joints = world.joints_to_look_at(point, offset_mm, -8.0, clock.now_s());
  if (!joints) return false;
  SimulatedRobot& robot = world.robot();
  if (robot.start_joint(*joints, 100.0, 1, clock.now_s()) != abb_status::ok) return false;
  clock.advance(*robot.motion_end_s(clock.now_s()) - clock.now_s() + 0.01);
  return robot.take_motion_done(clock.now_s()).has_value();
}

std::vector<Eigen::Vector2d> row_peaks(const std::vector<std::uint8_t>& image, int width, int height) {
  std::vector<Eigen::Vector2d> peaks;
  for (int v = 0; v < height; ++v) {
    const std::uint8_t* row = image.data() + static_cast<std::size_t>(v) * width;
    const int best = static_cast<int>(std::max_element(row, row + width) - row);
    if (row[best] < 40) continue;
    double sum = 0, weighted = 0;
    for (int u = std::max(0, best - 8); u <= std::min(width - 1, best + 8); ++u) {
      sum += row[u];
      weighted += row[u] * u;
    }
    peaks.emplace_back(weighted / sum, v);
  }
  return peaks;
}

}  // namespace scancell::simulators::testing
