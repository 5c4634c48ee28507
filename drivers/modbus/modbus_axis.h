#pragma once
// A stepper axis (turntable or calibration stage) behind a Modbus drive (modbus-axis.md), over a register
// bus (register_bus.h): libmodbus, TCP or RTU, for a drive on the wire, or the simulators' in-memory bus onto
// a simulated drive (driver "simulated"), so both run this one driver. The register map is a profile
// (axis_profile.h). libmodbus is kept out of this header.
//
// Request policy: every request has a response timeout (`response_timeout_ms`, capped by the caller's
// deadline) and is retried `retries` times after a timeout or a broken link (the link is reopened first);
// exception 0x06 (busy) is retried `busy_retries` times `busy_retry_delay_ms` apart; any other exception is
// reported with its code. While the link is lost (a request failed on it and none got through since) the
// axis shows `fault`.
//
// Keep-alive (issue 15): while connected and idle (no request for keepalive_interval_ms), a background
// poll reads the drive's status, so state() shows a dead or unplugged drive (`fault`) and an alarm raised
// at rest within interval + the request policy's time (≤ 0.5 s + (retries + 1) × response timeout).
//
// Re-home rule (issue 15): the axis refuses to move (DeviceError refused, AxisStatus::homing_required)
// until home() has run when (a) the profile's homed bit is clear at a connect or a poll (never homed, or a
// drive power cycle or alarm lost it), (b) the drive's position differs from the last one read before a
// reconnect or while idle (a power cycle restarts the count at 0; confirms the position where the profile
// has no homed bit), or (c) an alarm was seen and the profile has no homed bit to say the home survived.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include <nlohmann/json_fwd.hpp>

#include "drivers/axis.h"
#include "drivers/modbus/axis_profile.h"
#include "drivers/modbus/register_bus.h"

namespace scancell::drivers::modbus {

struct ModbusAxisOptions {
  // The link (LibmodbusBus); not used by an axis made over another bus.
  std::string transport = "tcp";  // "tcp" or "rtu"
  std::string host;               // tcp: the drive's (or gateway's) address
  std::uint16_t port = 502;       // tcp
  std::string device;             // rtu: serial device, e.g. /dev/ttyUSB0
  int baud = 115200;              // rtu
  char parity = 'N';              // rtu: 'N', 'E' or 'O'
  int data_bits = 8;              // rtu
  int stop_bits = 1;              // rtu
  AxisProfile profile = leadshine_profile();

  AxisKind kind = AxisKind::rotary;
  int pulses_per_revolution = 10000;      // motor pulses per motor revolution; checked against the drive
  double gear_ratio = 1.0;                // rotary: motor revolutions per table revolution
  double lead_mm = 5.0;                   // linear: millimetres per motor revolution
  int direction = +1;                     // +1: positive pulses are a positive position (CCW seen from above)
  std::int64_t zero_position_pulses = 0;  // drive position of the axis' zero (the cell calibration's)

  int tolerance_pulses = 2;       // |feedback − target| for "done"
  int start_timeout_ms = 200;     // a move that shows no start sign within this and is not at target fails
  int response_timeout_ms = 100;  // per request
  int retries = 2;                // after a timeout or a broken link
  int busy_retries = 3;           // after exception 0x06
  int busy_retry_delay_ms = 50;
  int poll_interval_ms = 10;               // status polling while a move runs
  int keepalive_interval_ms = 500;         // status poll of an idle axis (0: none)
  int acceleration_ms_per_1000_rpm = 200;  // ramps, the drive's unit
  int deceleration_ms_per_1000_rpm = 200;
  double max_speed = 90.0;             // the driver's speed limit, °/s or mm/s
  std::optional<double> min_position;  // the driver's travel limits, deg or mm (none: unlimited)
  std::optional<double> max_position;

  void Check() const;  // throws std::invalid_argument naming the field
  // Check() without the link's fields (transport … stop_bits): what an axis over another bus needs.
  void check_axis() const;
  // The keys of devices.turntable / devices.stage when driver = "modbus" (config/README.md); "profile" is
  // a built-in name or a profile object; unknown keys are refused.
  static ModbusAxisOptions from_json(const nlohmann::json& settings);
};

class ModbusAxis final : public Axis {
 public:
  // Over libmodbus, with the link of `options`.
  ModbusAxis(std::string name, ModbusAxisOptions options);
  // Over `bus` (the link fields of `options` are not used).
  ModbusAxis(std::string name, ModbusAxisOptions options, std::unique_ptr<RegisterBus> bus);
  ~ModbusAxis() override;

  // Opens the link, reads pulses per revolution (compared with config: a mismatch leaves the axis
  // connected, in fault, refusing every move) and the status.
  void connect(Deadline deadline) override;
  void disconnect() override;
  DeviceState state() const override;
  std::string state_detail() const override;

  AxisKind kind() const override { return options_.kind; }
  MoveId start_move(double position, double speed, Deadline deadline) override;
  AxisMoveResult wait_move(MoveId move, Deadline deadline) override;
  void stop(Deadline deadline) override;
  void home(Deadline deadline) override;
  void set_zero(Deadline deadline) override;
  void clear_alarm(Deadline deadline) override;
  AxisStatus status(Deadline deadline) override;

  // Conversions of this axis (public for tests and the daemon's display).
  std::int64_t pulses_from_position(double position) const;
  double position_from_pulses(std::int64_t pulses) const;
  // Motor rpm for an axis speed (°/s or mm/s).
  double motor_rpm_from_speed(double speed) const;
  // The time a trapezoidal move over `pulses` takes at `rpm` with the configured ramps, seconds.
  double trapezoid_time_s(std::int64_t pulses, double rpm) const;

 private:
  struct Move {
    MoveId id = 0;
    std::int64_t target_pulses = 0;
    std::int64_t start_feedback = 0;
    HostClock::time_point triggered;
    HostClock::time_point own_deadline;
    std::uint64_t stops_at_start = 0;  // stop_generation_ when the move was started
    bool triggered_at_all = false;     // false: already at the target, nothing sent
    bool started = false;
    bool finished = false;
  };
  struct DriveState {
    std::uint32_t status_bits = 0;
    std::int64_t feedback = 0;
  };

  // Runs one request with the policy above; `call(bus, timeout)` returns the bus' result.
  template <typename Call>
  int request(const char* what, Deadline deadline, Call&& call);
  void open_link(Deadline deadline);  // with link_mutex_ held; throws DeviceError(link_lost)
  std::uint32_t read_value(const RegisterField& field, const char* what, Deadline deadline);
  void write_value(const RegisterField& field, std::int64_t value, const char* what, Deadline deadline);
  void run_command(const std::vector<RegisterWrite>& writes, const char* what, Deadline deadline);
  // Status and feedback, recorded for the re-home rule (observe_locked); `position_may_change` while a
  // move, homing or set-zero runs.
  DriveState read_drive(Deadline deadline, bool position_may_change = false);
  bool bit(std::uint32_t bits, int number) const { return number >= 0 && ((bits >> number) & 1u); }
  [[noreturn]] void throw_alarm(Deadline deadline, const char* during);
  std::string alarm_text(int code) const;
  // Sends a quick stop; true when the drive took it.
  bool try_quick_stop();
  // A move abandoned on a lost link is stopped as soon as the link is back, before anything else.
  void stop_abandoned_move(Deadline deadline);
  void check_connection_and_config() const;
  void keepalive_loop();
  // With state_mutex_ held: records what a status read saw (alarm, homed bit, feedback) and applies the
  // re-home rule to it; `moving` says whether a move may have changed the feedback since the last read.
  void observe_locked(const DriveState& drive, bool moving);
  void require_homing_locked(const std::string& why);
  void motion_commanded();                        // without state_mutex_ held
  void settled_at_locked(std::int64_t feedback);  // with state_mutex_ held

  ModbusAxisOptions options_;
  mutable std::mutex link_mutex_;  // the bus: one request at a time
  std::unique_ptr<RegisterBus> bus_;

  mutable std::mutex state_mutex_;
  bool connected_ = false;
  std::string configuration_error_;  // pulses per revolution differ from config
  bool homing_required_ = false;     // the re-home rule above; cleared by home()
  std::string homing_reason_;
  bool abandoned_move_ = false;  // a failed move whose quick stop did not get through
  bool alarm_active_ = false;    // the drive was last seen in alarm
  std::string link_failure_;     // why the last request failed on a lost link; empty once one got through
  std::string detail_;
  std::optional<Move> move_;
  std::atomic<std::uint64_t> stop_generation_{0};
  std::optional<std::int64_t> last_feedback_;  // the last feedback read, kept across reconnects
  bool alarm_seen_ = false;                    // an alarm since the last homing (rule (c))
  // A command that may move the motor (trigger, home, set zero, quick stop) went out and the drive was not
  // yet seen at rest after it (the re-home rule's reference reads wait for that).
  bool motion_outstanding_ = false;
  HostClock::time_point last_motion_command_{};
  std::atomic<std::int64_t> last_request_ns_{0};  // host steady-clock time of the last request
  bool stopping_ = false;
  std::condition_variable keepalive_wake_;
  std::thread keepalive_thread_;
  MoveId next_move_id_ = 1;
};

}  // namespace scancell::drivers::modbus
