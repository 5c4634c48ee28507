#pragma once
// The robot interface (abb-link.md): moves answered at once and completed later, stop, the pose on request
// and as a stream whose samples carry host-monotonic times mapped from the controller's clock, and the
// controller's status. Implementations: drivers/abb (the scanlink client) and the simulators.
// Poses are the flange (tool0) in the robot base frame, millimetres; joints in degrees.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "drivers/device.h"
#include "geometry/pose_interpolation.h"
#include "geometry/rigid_transform.h"

namespace scancell::drivers {

using JointsDeg = std::array<double, 6>;

// The controller's status flags (STATUS and POSE_SAMPLE of abb-link.md).
struct RobotFlags {
  bool motors_on = false;
  bool automatic = false;
  bool moving = false;
  bool in_position = false;
  bool error = false;

  static RobotFlags from_bits(std::uint32_t bits);
  std::uint32_t bits() const;
};

struct RobotStatus {
  RobotFlags flags;
  // Status of the last move that ended badly (−7 stopped, −4/−8 failed), 0 if none since the last accepted
  // move.
  int last_move_status = 0;
};

// One pose of the robot, read on request or from the stream.
struct RobotSample {
  // When the controller read the pose, on the host's monotonic clock (mapped from controller_time_s).
  double time_s = 0.0;
  // The controller's own clock, seconds (not wall time).
  double controller_time_s = 0.0;
  geometry::Isometry3 base_from_flange = geometry::Isometry3::Identity();
  JointsDeg joints_deg{};
  RobotFlags flags;  // only in stream samples; default (all false) for GET_POSE
  // Stream samples: the sample's number since the stream (re)started; GET_POSE: 0.
  std::uint32_t sequence = 0;

  geometry::TimedPose timed_pose() const { return {time_s, base_from_flange}; }
};

struct RobotMoveResult {
  bool reached = false;  // true: the target was reached; false: stopped on request (stop())
  // Where the move ended (MOTION_DONE's time and pose; joints are not in MOTION_DONE and stay zero).
  RobotSample end;
};

class Robot : public Device {
 public:
  // The controller's identity line (abb-link.md INFO): "robot_type=…;serial=…;robotware=…;module=…".
  virtual std::string info(Deadline deadline) = 0;
  virtual RobotStatus status(Deadline deadline) = 0;
  virtual RobotSample get_pose(Deadline deadline) = 0;

  // Starts a linear move of the flange to `base_from_flange` at constant `speed_mm_s`, ending at a fine
  // point. Returns once the controller accepted it; throws DeviceError(refused) with the controller's status
  // as the code when it did not. Only one move at a time.
  virtual MoveId move_linear(const geometry::Isometry3& base_from_flange, double speed_mm_s, Deadline deadline) = 0;
  // Starts a joint move; speed_percent of the controller's maximum joint speed, 0 < p ≤ 100.
  virtual MoveId move_joints(const JointsDeg& joints_deg, double speed_percent, Deadline deadline) = 0;
  // Waits for the move's end. Returns reached or stopped; throws DeviceError(motion_failed) when it failed,
  // DeviceError(link_lost) when the link dropped under it (the controller then stops the move),
  // DeviceError(timeout) at the deadline, DeviceError(protocol) when its end came in a malformed frame. On a
  // timeout or a protocol error the driver has stopped the robot itself (or tried to, bounded, and says so
  // in the message); a caller may still call stop().
  virtual RobotMoveResult wait_move(MoveId move, Deadline deadline) = 0;
  // Stops the move in progress (if any) through the stream port, so it works while the command port is
  // busy, and again through the command port when the stream port does not answer. Returns once the
  // controller acknowledged the stop.
  virtual void stop(Deadline deadline) = 0;

  // Starts (or re-periods) the pose stream, period_ms ≥ 4. Samples collect in a bounded history.
  virtual void start_pose_stream(int period_ms, Deadline deadline) = 0;
  virtual void stop_pose_stream(Deadline deadline) = 0;
  // Stream samples with from_s ≤ time_s ≤ to_s, oldest first (what the history still holds).
  virtual std::vector<RobotSample> pose_samples(double from_s, double to_s) const = 0;
  // Waits until a stream sample with time_s ≥ time_s has arrived; false at the deadline.
  virtual bool wait_for_sample_after(double time_s, Deadline deadline) = 0;

 protected:
  using Device::Device;
};

// The TimedPose view of stream samples, for geometry::interpolate_pose_at.
std::vector<geometry::TimedPose> timed_poses(const std::vector<RobotSample>& samples);

}  // namespace scancell::drivers
