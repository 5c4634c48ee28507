#include "drivers/robot.h"

namespace scancell::drivers {

RobotFlags RobotFlags::from_bits(std::uint32_t bits) {
  RobotFlags flags;
  flags.motors_on = bits & 0x01u;
  flags.automatic = bits & 0x02u;
  flags.moving = bits & 0x04u;
  flags.in_position = bits & 0x08u;
  flags.error = bits & 0x10u;
  return flags;
}

std::uint32_t RobotFlags::bits() const {
  return (motors_on ? 0x01u : 0u) | (automatic ? 0x02u : 0u) | (moving ? 0x04u : 0u) | (in_position ? 0x08u : 0u) |
         (error ? 0x10u : 0u);
}

std::vector<geometry::TimedPose> timed_poses(const std::vector<RobotSample>& samples) {
  std::vector<geometry::TimedPose> poses;
  poses.reserve(samples.size());
  for (const RobotSample& sample : samples) poses.push_back(sample.timed_pose());
  return poses;
}

}  // namespace scancell::drivers
