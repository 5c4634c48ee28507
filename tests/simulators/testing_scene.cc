#include "testing_scene.h"

#include <algorithm>
#include <stdexcept>

#include "optics/laser_plane.h"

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
  const optics::CameraModel& camera = world.camera_model();
  const optics::LaserPlane& plane = world.scene().laser_plane;
  const Eigen::Vector3d axis = camera.camera_from_scanner().linear().transpose() * Eigen::Vector3d::UnitZ();
  const auto field = optics::intersect(optics::Ray3{camera.camera_centre_scanner_mm(), axis}, plane);
  if (!field) return false;
  // Scanner z up (the camera looks down), turned about the vertical until the robot can reach it; the field
  // centre, pushed off the plane by offset, on the point, and a little deeper so the lit part of a ball
  // lies in the middle of the depth of field.
  SimulatedRobot& robot = world.robot();
  const Eigen::Vector3d in_scanner = *field + offset_mm * plane.normal + Eigen::Vector3d(0, 0, -8.0);
  Irb4400Model::IkResult ik;
  for (int yaw_deg = 0; yaw_deg < 360 && ik.status != Irb4400Model::IkStatus::kOk; yaw_deg += 15) {
    geometry::Isometry3 base_from_scanner = geometry::rotation_about_z(geometry::radians_from_degrees(yaw_deg));
    base_from_scanner.translation() = point - base_from_scanner.linear() * in_scanner;
    const geometry::Isometry3 base_from_flange = base_from_scanner * world.scene().flange_from_scanner.inverse();
    ik = robot.nominal_model().inverse_nearest(base_from_flange, robot.sample(clock.now_s()).joints_deg);
  }
  if (ik.status != Irb4400Model::IkStatus::kOk) return false;
  if (robot.start_joint(ik.joints_deg, 100.0, 1, clock.now_s()) != kAbbOk) return false;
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
