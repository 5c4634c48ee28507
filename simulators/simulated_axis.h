#pragma once
// A simulated stepper drive with the default register profile of modbus-axis.md (Leadshine-style
// "PR0 immediate trigger"): parameters in holding registers, 32-bit values high word first, moves with a
// trapezoidal profile in motor pulses, homing, set-zero, quick stop, alarms and their clearing. The
// turntable and the calibration stage are each one of these behind a gear or a lead screw (the world holds
// that geometry). Thread-safe; every call takes the world time it refers to.

#include <cstdint>
#include <mutex>
#include <optional>
#include <string>

#include "simulators/motion_profile.h"

namespace scancell::simulators {

// Register addresses of the default profile (modbus-axis.md). Kept together so another profile (Oriental
// Motor AZ) could be added as a second map; only this one is implemented.
struct AxisRegisterMap {
  std::uint16_t pulses_per_revolution = 0x0000;  // u32, 0x0000/01
  std::uint16_t pr0_mode = 0x6200;               // 0x01 absolute, 0x41 relative, 0x02 velocity
  std::uint16_t pr0_target = 0x6201;             // i32, 0x6201/02
  std::uint16_t pr0_velocity_rpm = 0x6203;
  std::uint16_t pr0_acceleration = 0x6204;  // ms per 1000 rpm
  std::uint16_t pr0_deceleration = 0x6205;
  std::uint16_t command = 0x6002;            // 0x10 + n run PRn, 0x20 home, 0x21 set zero, 0x40 quick stop
  std::uint16_t feedback_position = 0x1014;  // i32, 0x1014/15
  std::uint16_t motion_status = 0x1003;      // bit 0 fault, 1 enabled, 2 running, 4 done, 5 homed
  std::uint16_t alarm_code = 0x2203;
  std::uint16_t control_word = 0x1801;  // 0x1111 clears the alarm
};

inline constexpr std::uint16_t kAxisStatusFault = 1u << 0;
inline constexpr std::uint16_t kAxisStatusEnabled = 1u << 1;
inline constexpr std::uint16_t kAxisStatusRunning = 1u << 2;
inline constexpr std::uint16_t kAxisStatusDone = 1u << 4;
inline constexpr std::uint16_t kAxisStatusHomed = 1u << 5;

// Modbus exception codes the drive answers with.
inline constexpr int kModbusIllegalFunction = 0x01;
inline constexpr int kModbusIllegalDataAddress = 0x02;
inline constexpr int kModbusIllegalDataValue = 0x03;

struct AxisOptions {
  std::string name = "axis";
  std::uint32_t pulses_per_revolution = 10000;
  // The drive's speed limit; a PR0 velocity above it is clamped, as drives do.
  double max_rpm = 3000.0;
  // Homing: the home switch sits at this motor position (pulses from where the drive was powered on), and
  // is approached at this speed with these ramps.
  double home_switch_pulses = 1500.0;
  double homing_rpm = 300.0;
  double homing_ramp_ms_per_1000rpm = 200.0;
  // Quick stop ramp.
  double quick_stop_ms_per_1000rpm = 20.0;
  // Whether the drive reports itself homed at power-on (a drive with an absolute encoder, or one homed by
  // the operator before the job).
  bool homed_at_power_on = true;
  // Whether an alarm loses the homed state (modbus-axis.md: moves are then refused until homed again).
  bool alarm_clears_homed = true;
  // Drive seconds from a trigger (run PR0, home) to the motor's first step. Until then the drive shows
  // what it showed before — not running, and the old "done" still set — which is the stale-done race of
  // modbus-axis.md that the driver must not fall for. Default 20 ms: a stepper drive's command-to-motion
  // latency is a few to some tens of ms (not in the Leadshine manuals we have: measure it on site, the
  // driver's start timeout is 200 ms).
  double start_latency_s = 0.020;
  void Check() const;  // throws std::invalid_argument naming the field
};

class SimulatedAxis {
 public:
  explicit SimulatedAxis(const AxisOptions& options, const AxisRegisterMap& map = {});

  const AxisOptions& options() const { return options_; }
  const AxisRegisterMap& register_map() const { return map_; }

  // A holding register, or nothing for an address the drive does not have.
  std::optional<std::uint16_t> read_register(std::uint16_t address, double world_s);
  // Whether the address exists and may be written (0 = yes, else the Modbus exception code).
  int check_write(std::uint16_t address) const;
  // Writes one register (0 or the exception code). A write to the command register acts at once.
  int write_register(std::uint16_t address, std::uint16_t value, double world_s);
  // A Modbus request on the registers (0 or the exception code to answer with), the one place that says
  // what FC03 and FC16 do on this drive, for every transport (the TCP server, the in-memory bus):
  // FC03 reads `count` registers, every address must exist; FC16 writes all or nothing (every address must
  // be writable before any is written).
  int read_registers(std::uint16_t address, int count, std::uint16_t* words, double world_s);
  int write_registers(std::uint16_t address, int count, const std::uint16_t* words, double world_s);

  // Ground truth: the motor's position in pulses from where the drive was powered on (homing and set-zero
  // do not change it), and the feedback the drive reports (pulses from the drive's zero).
  double motor_position_pulses(double world_s);
  double feedback_pulses(double world_s);
  // Where the drive's zero is in motor pulses from power-on.
  double zero_offset_pulses();
  std::uint16_t status_bits(double world_s);
  bool running(double world_s);

  // Faults: the drive trips with `alarm_code` (stops at once, fault bit set); 0 clears as 0x1111 would.
  void raise_alarm(std::uint16_t alarm_code, double world_s);
  // The drive loses power and comes back: the motor stops where it is, the alarm and the PR0 registers
  // are reset, and the feedback restarts at 0 where it stands, not homed — unless homed_at_power_on (an
  // absolute encoder), which keeps its zero and reports itself homed. The link servers drop their
  // connections too (ModbusAxisServer::drop_links).
  void power_cycle(double world_s);
  std::uint16_t alarm_code();

 private:
  enum class MotionKind { kMove, kHome };
  struct Motion {
    MotionKind kind = MotionKind::kMove;
    double start_s = 0.0;      // the first step (the trigger + start_latency_s)
    bool done_before = true;   // the done bit shown until start_s
    double from_pulses = 0.0;  // motor position
    double direction = 1.0;
    TrapezoidProfile profile;
  };

  void advance_locked(double world_s);
  double motor_position_locked(double world_s) const;
  void start_motion_locked(MotionKind kind, double target_motor_pulses, double rpm, double accel_ms, double decel_ms,
                           double world_s);
  void run_pr0_locked(double world_s);
  double pulses_per_s2(double ms_per_1000rpm) const;
  std::uint16_t status_locked(double world_s) const;

  AxisOptions options_;
  AxisRegisterMap map_;
  std::mutex mutex_;
  std::uint32_t pulses_per_revolution_;
  std::uint16_t pr0_mode_ = 0x01;
  std::int32_t pr0_target_ = 0;
  std::uint16_t pr0_target_high_ = 0;
  std::uint16_t pr0_target_low_ = 0;
  std::uint16_t pr0_velocity_rpm_ = 60;
  std::uint16_t pr0_acceleration_ = 100;
  std::uint16_t pr0_deceleration_ = 100;
  std::uint16_t last_command_ = 0;
  std::uint16_t control_word_ = 0;
  std::uint16_t alarm_code_ = 0;
  double rest_motor_pulses_ = 0.0;
  double zero_offset_pulses_ = 0.0;
  bool done_ = true;
  bool homed_ = true;
  std::optional<Motion> motion_;
};

}  // namespace scancell::simulators
