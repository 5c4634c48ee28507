#pragma once
// The axis interface (modbus-axis.md): a rotary turntable (positions in degrees) or a linear stage
// (positions in millimetres) driven by a stepper drive. Moves are absolute, from the axis' zero (drive
// position 0 plus the configured offset). Implementations: drivers/modbus and the simulators.

#include <cstdint>
#include <string>

#include "drivers/device.h"

namespace scancell::drivers {

enum class AxisKind {
  rotary,  // positions in degrees, speeds in °/s (the turntable)
  linear,  // positions in millimetres, speeds in mm/s (the calibration stage)
};

struct AxisStatus {
  bool fault = false;
  bool enabled = false;
  bool running = false;
  bool done = false;  // in position
  bool homed = false;
  // The axis may not move before it is homed (never homed, its home lost in an alarm or a power cycle, its
  // position changed while the link was down): start_move() refuses with homing_reason.
  bool homing_required = false;
  std::string homing_reason;
  int alarm_code = 0;      // the drive's alarm code, 0 when none
  std::string alarm_text;  // the alarm's meaning from the profile ("over-current"), empty when none
  double position = 0.0;   // feedback, in the axis' unit (deg or mm) from the axis' zero
};

struct AxisMoveResult {
  bool reached = false;   // true: at the target within tolerance; false: stopped on request
  double position = 0.0;  // feedback where the move ended, deg or mm
};

class Axis : public Device {
 public:
  virtual AxisKind kind() const = 0;

  // Starts an absolute move to `position` (deg or mm) at `speed` (°/s or mm/s). Returns once the drive has
  // been told; throws DeviceError(refused) when the axis may not move (homing required — see
  // AxisStatus::homing_required —, pulses per revolution differ from config, …), DeviceError(alarm) when the
  // drive is in alarm.
  virtual MoveId start_move(double position, double speed, Deadline deadline) = 0;
  // Waits until the move is done (done bit and feedback within tolerance of the target). Throws
  // DeviceError(alarm) with the alarm's meaning, (motion_failed) when the drive did not start or missed its
  // own deadline, (link_lost)/(timeout) on the link. On any throw the driver has tried to stop the drive.
  virtual AxisMoveResult wait_move(MoveId move, Deadline deadline) = 0;
  // Quick stop; a move started before it then returns reached = false from wait_move (whether the wait
  // began before or after the stop).
  virtual void stop(Deadline deadline) = 0;
  // Runs the drive's homing and waits for the homed bit; the axis' zero stays as configured.
  virtual void home(Deadline deadline) = 0;
  // Makes the current position the drive's position 0 (the drive's "set zero here").
  virtual void set_zero(Deadline deadline) = 0;
  // Clears the drive's alarm and reads the status again.
  virtual void clear_alarm(Deadline deadline) = 0;
  virtual AxisStatus status(Deadline deadline) = 0;

  // start_move + wait_move under one deadline.
  AxisMoveResult move_to(double position, double speed, Deadline deadline) {
    return wait_move(start_move(position, speed, deadline), deadline);
  }

 protected:
  using Device::Device;
};

}  // namespace scancell::drivers
