#pragma once
// Helpers for the simulator's tests: a noiseless scene, a robot pose that shows an object to the scanner,
// and a plain per-row stripe extractor (independent of the product's).
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "simulators/world.h"

namespace scancell::simulators::testing {

// The default scene with every noise source off (robot, stripe) and no static kinematic error.
SceneConfig quiet_scene();
std::size_t object_index(const SceneConfig& scene, const std::string& name);
// Moves the robot (joint move on a manual clock) so that the laser plane passes `offset_mm` from `point`
// (base frame) in the middle of the measuring field, the scanner looking straight down. False when the
// robot cannot reach that pose.
bool move_scanner_to_look_at(World& world, WorldClock& clock, const Eigen::Vector3d& point, double offset_mm);
// Centre of gravity around each row's maximum, for rows whose maximum is at least 40 DN.
std::vector<Eigen::Vector2d> row_peaks(const std::vector<std::uint8_t>& image, int width, int height);

}  // namespace scancell::simulators::testing
