// The in-process turntable and stage: drivers::Axis over the world's SimulatedAxis drives, written and read
// register by register as drivers/modbus does with the default profile (modbus-axis.md), so homing, ramps,
// alarms and quick stops are the simulated drive's own.

#include <cmath>
#include <limits>
#include <optional>
#include <thread>

#include "drivers/modbus/axis_profile.h"
#include "simulators/in_process_link.h"

namespace scancell::simulators {
namespace {

using drivers::Deadline;
using drivers::DeviceError;
using drivers::DeviceErrorKind;
using drivers::DeviceState;
using drivers::HostClock;
using drivers::MoveId;

// Commands of the default profile (modbus-axis.md).
constexpr std::uint16_t kRunPr0 = 0x10;
constexpr std::uint16_t kHome = 0x20;
constexpr std::uint16_t kSetZero = 0x21;
constexpr std::uint16_t kQuickStop = 0x40;
constexpr std::uint16_t kClearAlarm = 0x1111;
constexpr std::uint16_t kAbsoluteMode = 0x01;
// A move must be done within this factor of its ramp time plus the slack (as drivers/modbus).
constexpr double kMoveDeadlineFactor = 1.5;
constexpr double kMoveDeadlineSlackS = 1.0;
constexpr auto kQuickStopBudget = std::chrono::milliseconds(300);

std::string hex(int value) {
  char text[16];
  std::snprintf(text, sizeof text, "0x%04X", value);
  return text;
}

class InProcessAxis final : public drivers::Axis {
 public:
  InProcessAxis(std::string name, std::shared_ptr<InProcessCell> cell, InProcessLink& link, bool turntable,
                InProcessAxisOptions options)
      : Axis(std::move(name)), cell_(std::move(cell)), link_(link),
        drive_(turntable ? cell_->world().turntable() : cell_->world().stage()), options_(options),
        kind_(turntable ? drivers::AxisKind::rotary : drivers::AxisKind::linear),
        alarms_(drivers::modbus::leadshine_profile().alarms) {
    const SceneConfig& scene = cell_->world().scene();
    pulses_per_revolution_ = turntable ? scene.turntable.axis.pulses_per_revolution : scene.stage.axis.pulses_per_revolution;
    // The driver's nominal conversion (what config would say): the gear or the lead screw, and the sign.
    pulses_per_unit_ = turntable ? pulses_per_revolution_ * scene.turntable.gear_ratio / 360.0
                                 : pulses_per_revolution_ / scene.stage.lead_mm_per_rev;
    direction_ = turntable ? scene.turntable.direction : scene.stage.direction;
  }

  void connect(Deadline deadline) override {
    const std::uint64_t generation = link_.open(deadline, "connect");
    {
      std::lock_guard lock(mutex_);
      generation_ = generation;
    }
    // A move abandoned on a lost link is stopped as soon as the link is back, before anything else.
    stop_abandoned_move(deadline);
    const std::uint32_t drive_ppr = (std::uint32_t{read(map().pulses_per_revolution, "read pulses per revolution", deadline)} << 16) |
                                    read(map().pulses_per_revolution + 1, "read pulses per revolution", deadline);
    const std::uint16_t bits = read(map().motion_status, "read status", deadline);
    std::lock_guard lock(mutex_);
    connected_ = true;
    configuration_error_.clear();
    if (drive_ppr != pulses_per_revolution_) {
      configuration_error_ = "the drive has " + std::to_string(drive_ppr) + " pulses per revolution, the scene says " +
                             std::to_string(pulses_per_revolution_) + ": every move is refused until they agree";
    }
    alarm_active_ = bits & kAxisStatusFault;
    detail_ = !configuration_error_.empty() ? configuration_error_
              : alarm_active_               ? "drive in alarm at connect"
                                            : "in-process drive (default profile)";
  }

  void disconnect() override {
    bool moving = false;
    {
      std::lock_guard lock(mutex_);
      moving = connected_ && move_ && !move_->finished && move_->triggered;
    }
    if (moving) try_quick_stop();
    std::lock_guard lock(mutex_);
    connected_ = false;
  }

  DeviceState state() const override {
    std::lock_guard lock(mutex_);
    if (!connected_) return DeviceState::disconnected;
    if (!configuration_error_.empty() || alarm_active_ || link_failed_) return DeviceState::fault;
    if (move_ && !move_->finished) return DeviceState::busy;
    return DeviceState::ready;
  }

  std::string state_detail() const override {
    std::lock_guard lock(mutex_);
    return detail_;
  }

  drivers::AxisKind kind() const override { return kind_; }

  MoveId start_move(double position, double speed, Deadline deadline) override {
    check_connected(true);
    const char* unit = kind_ == drivers::AxisKind::rotary ? "°" : " mm";
    if (!std::isfinite(position)) throw DeviceError(name(), DeviceErrorKind::refused, "target position is not finite");
    if (!std::isfinite(speed) || speed <= 0.0 || speed > options_.max_speed) {
      throw DeviceError(name(), DeviceErrorKind::refused,
                        "speed " + std::to_string(speed) + unit + "/s is outside (0, " + std::to_string(options_.max_speed) + "]");
    }
    {
      std::lock_guard lock(mutex_);
      if (homing_required_) {
        throw DeviceError(name(), DeviceErrorKind::refused, "the drive lost its home after an alarm: home the axis before moving");
      }
      if (move_ && !move_->finished) throw DeviceError(name(), DeviceErrorKind::refused, "a move is already running");
    }
    const std::int64_t target = std::llround(position * pulses_per_unit_ * direction_);
    if (target < std::numeric_limits<std::int32_t>::min() || target > std::numeric_limits<std::int32_t>::max()) {
      throw DeviceError(name(), DeviceErrorKind::refused, "target is beyond the drive's 32-bit position range");
    }
    stop_abandoned_move(deadline);
    const std::uint16_t bits = read(map().motion_status, "read status", deadline);
    if (bits & kAxisStatusFault) throw_alarm(deadline, "before the move");
    const std::int64_t feedback = read_feedback(deadline);
    const double rpm = std::max(1.0, std::round(speed * pulses_per_unit_ / pulses_per_revolution_ * 60.0));
    Move move;
    move.stops_at_start = stop_generation_.load();
    move.target_pulses = target;
    move.start_feedback = feedback;
    if (std::llabs(feedback - target) > options_.tolerance_pulses) {
      // Target, velocity and ramps first, then the trigger (modbus-axis.md).
      write(map().pr0_mode, kAbsoluteMode, "write PR0 mode", deadline);
      write(map().pr0_target, static_cast<std::uint16_t>((static_cast<std::uint32_t>(target) >> 16) & 0xFFFF), "write target", deadline);
      write(map().pr0_target + 1, static_cast<std::uint16_t>(static_cast<std::uint32_t>(target) & 0xFFFF), "write target", deadline);
      write(map().pr0_velocity_rpm, static_cast<std::uint16_t>(std::min(rpm, 65535.0)), "write velocity", deadline);
      write(map().pr0_acceleration, static_cast<std::uint16_t>(options_.ramp_ms_per_1000_rpm), "write acceleration", deadline);
      write(map().pr0_deceleration, static_cast<std::uint16_t>(options_.ramp_ms_per_1000_rpm), "write deceleration", deadline);
      write(map().command, kRunPr0, "trigger the move", deadline);
      move.triggered = true;
      move.triggered_at = HostClock::now();
      const double allowed_world_s = kMoveDeadlineFactor * ramp_time_s(std::llabs(target - feedback), rpm);
      move.own_deadline = move.triggered_at + std::chrono::duration_cast<HostClock::duration>(std::chrono::duration<double>(
                                                  allowed_world_s / cell_->clock().time_scale() + kMoveDeadlineSlackS));
    } else {
      move.finished = true;  // already there: nothing is triggered (modbus-axis.md)
    }
    std::lock_guard lock(mutex_);
    move.id = next_move_id_++;
    move_ = move;
    return move.id;
  }

  drivers::AxisMoveResult wait_move(MoveId id, Deadline deadline) override {
    Move move;
    {
      std::lock_guard lock(mutex_);
      if (!move_ || move_->id != id) throw std::invalid_argument(name() + ": move " + std::to_string(id) + " is not the latest move");
      move = *move_;
    }
    // A stop since the move was started (also one before this wait began) ends it unreached.
    const std::uint64_t stops_before = move.stops_at_start;
    auto finish = [&](bool reached, std::int64_t feedback) {
      std::lock_guard lock(mutex_);
      if (move_ && move_->id == id) move_->finished = true;
      return drivers::AxisMoveResult{reached, position_from_pulses(feedback)};
    };
    // On any failure the driver tries to stop the drive; a stop that does not get through is sent again as
    // soon as the link is back, before anything else.
    auto fail = [&] {
      const bool stopped = try_quick_stop();
      std::lock_guard lock(mutex_);
      if (!stopped) abandoned_move_ = true;
      if (move_ && move_->id == id) move_->finished = true;
    };
    if (!move.triggered) return finish(true, read_feedback(deadline));
    const auto start_deadline = move.triggered_at + std::chrono::milliseconds(options_.start_timeout_ms);
    for (;;) {
      std::uint16_t bits = 0;
      std::int64_t feedback = 0;
      try {
        bits = read(map().motion_status, "read status", deadline);
        feedback = read_feedback(deadline);
      } catch (const DeviceError&) {
        fail();
        throw;
      }
      const auto now = HostClock::now();
      const bool at_target = std::llabs(feedback - move.target_pulses) <= options_.tolerance_pulses;
      if (bits & kAxisStatusFault) {
        fail();
        throw_alarm(deadline, "during the move");
      }
      if (stop_generation_.load() != stops_before) return finish(false, feedback);
      if (!move.started && ((bits & kAxisStatusRunning) || std::llabs(feedback - move.start_feedback) > options_.tolerance_pulses)) {
        move.started = true;
      }
      if (move.started && (bits & kAxisStatusDone) && !(bits & kAxisStatusRunning) && at_target) return finish(true, feedback);
      if (!move.started && now >= start_deadline) {
        if (at_target) return finish(true, feedback);
        fail();
        throw DeviceError(name(), DeviceErrorKind::motion_failed,
                          "drive did not start within " + std::to_string(options_.start_timeout_ms) + " ms of the trigger");
      }
      if (now >= move.own_deadline) {
        fail();
        throw DeviceError(name(), DeviceErrorKind::motion_failed,
                          "move not done within its deadline: feedback " + std::to_string(feedback) + ", target " +
                              std::to_string(move.target_pulses) + " pulses");
      }
      if (now >= deadline) {
        fail();
        throw DeviceError(name(), DeviceErrorKind::timeout, "move not done by the caller's deadline; the drive was told to stop");
      }
      std::this_thread::sleep_for(std::min<HostClock::duration>(std::chrono::milliseconds(options_.poll_interval_ms), deadline - now));
    }
  }

  void stop(Deadline deadline) override {
    check_connected(false);
    ++stop_generation_;
    write(map().command, kQuickStop, "quick stop", deadline);
  }

  void home(Deadline deadline) override {
    check_connected(false);
    stop_abandoned_move(deadline);
    if (read(map().motion_status, "read status", deadline) & kAxisStatusFault) throw_alarm(deadline, "before homing");
    write(map().command, kHome, "start homing", deadline);
    const auto triggered = HostClock::now();
    for (;;) {
      std::uint16_t bits = 0;
      try {
        bits = read(map().motion_status, "read status", deadline);
      } catch (const DeviceError&) {
        try_quick_stop();
        throw;
      }
      if (bits & kAxisStatusFault) {
        try_quick_stop();
        throw_alarm(deadline, "during homing");
      }
      const bool settled = !(bits & kAxisStatusRunning) &&
                           HostClock::now() - triggered >= std::chrono::milliseconds(options_.poll_interval_ms);
      if (settled && (bits & kAxisStatusDone) && (bits & kAxisStatusHomed)) {
        std::lock_guard lock(mutex_);
        homing_required_ = false;
        detail_ = "homed";
        return;
      }
      if (HostClock::now() >= deadline) {
        try_quick_stop();
        throw DeviceError(name(), DeviceErrorKind::timeout, "homing not finished by the deadline; the drive was told to stop");
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(options_.poll_interval_ms));
    }
  }

  void set_zero(Deadline deadline) override {
    check_connected(true);
    write(map().command, kSetZero, "set zero", deadline);
    if (std::llabs(read_feedback(deadline)) > options_.tolerance_pulses) {
      throw DeviceError(name(), DeviceErrorKind::motion_failed, "set zero sent but the feedback is not 0 (is the axis moving?)");
    }
  }

  void clear_alarm(Deadline deadline) override {
    check_connected(false);
    write(map().control_word, kClearAlarm, "clear alarm", deadline);
    const std::uint16_t bits = read(map().motion_status, "read status", deadline);
    std::lock_guard lock(mutex_);
    alarm_active_ = bits & kAxisStatusFault;
    if (alarm_active_) {
      detail_ = "drive alarm still set after clearing";
    } else if (!(bits & kAxisStatusHomed)) {
      homing_required_ = true;
      detail_ = "alarm cleared; the drive lost its home: moves are refused until it is homed";
    } else {
      detail_ = "alarm cleared";
    }
  }

  drivers::AxisStatus status(Deadline deadline) override {
    check_connected(false);
    stop_abandoned_move(deadline);
    const std::uint16_t bits = read(map().motion_status, "read status", deadline);
    drivers::AxisStatus result;
    result.fault = bits & kAxisStatusFault;
    result.enabled = bits & kAxisStatusEnabled;
    result.running = bits & kAxisStatusRunning;
    result.done = bits & kAxisStatusDone;
    result.homed = bits & kAxisStatusHomed;
    result.position = position_from_pulses(read_feedback(deadline));
    if (result.fault) {
      result.alarm_code = read(map().alarm_code, "read alarm", deadline);
      result.alarm_text = alarm_text(result.alarm_code);
    }
    return result;
  }

 private:
  struct Move {
    MoveId id = 0;
    std::int64_t target_pulses = 0;
    std::int64_t start_feedback = 0;
    HostClock::time_point triggered_at;
    HostClock::time_point own_deadline;
    std::uint64_t stops_at_start = 0;  // stop_generation_ when the move was started
    bool triggered = false;
    bool started = false;
    bool finished = false;
  };

  const AxisRegisterMap& map() const { return drive_.register_map(); }
  double world_now() const { return cell_->clock().now_s(); }
  double position_from_pulses(std::int64_t pulses) const { return direction_ * pulses / pulses_per_unit_; }

  // The trapezoid (or triangle) time of a move over `pulses` at `rpm` with the configured ramps, world s.
  double ramp_time_s(std::int64_t pulses, double rpm) const {
    const double speed = rpm / 60.0 * pulses_per_revolution_;  // pulses/s
    const double acceleration = (1000.0 / 60.0 * pulses_per_revolution_) / (options_.ramp_ms_per_1000_rpm * 1e-3);
    const double ramp_pulses = speed * speed / acceleration;  // up and down
    if (pulses <= ramp_pulses) return 2.0 * std::sqrt(pulses / acceleration);
    return (pulses - ramp_pulses) / speed + 2.0 * speed / acceleration;
  }

  void check_connected(bool config_matters) const {
    std::lock_guard lock(mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, "not connected");
    if (config_matters && !configuration_error_.empty()) {
      throw DeviceError(name(), DeviceErrorKind::configuration, configuration_error_);
    }
  }

  // One Modbus request over the link. Like drivers/modbus, a link that dropped is reopened at once (its
  // retries), and one that is down fails with link_lost; the device then shows `fault` until a request
  // gets through again.
  void transact(const std::string& what, Deadline deadline) {
    std::uint64_t generation = 0;
    {
      std::lock_guard lock(mutex_);
      generation = generation_;
    }
    try {
      if (!link_.intact(generation)) generation = link_.open(deadline, what + " (reopening the link)");
      link_.request(generation, what, deadline);
    } catch (const DeviceError& error) {
      std::lock_guard lock(mutex_);
      if (error.kind() == DeviceErrorKind::link_lost) {
        link_failed_ = true;
        detail_ = error.what();
      }
      throw;
    }
    std::lock_guard lock(mutex_);
    generation_ = generation;
    if (link_failed_) {
      link_failed_ = false;
      detail_ = "link back";
    }
  }

  std::uint16_t read(std::uint16_t address, const std::string& what, Deadline deadline) {
    transact(what, deadline);
    const auto value = drive_.read_register(address, world_now());
    if (!value) throw DeviceError(name(), DeviceErrorKind::protocol, what + ": Modbus exception 0x02 (illegal data address)", 2);
    return *value;
  }

  void write(std::uint16_t address, std::uint16_t value, const std::string& what, Deadline deadline) {
    transact(what, deadline);
    if (const int exception = drive_.write_register(address, value, world_now())) {
      throw DeviceError(name(), DeviceErrorKind::refused, what + ": Modbus exception " + hex(exception), exception);
    }
  }

  std::int64_t read_feedback(Deadline deadline) {
    const std::uint32_t high = read(map().feedback_position, "read feedback", deadline);
    const std::uint32_t low = read(map().feedback_position + 1, "read feedback", deadline);
    return static_cast<std::int32_t>((high << 16) | low);
  }

  std::string alarm_text(int code) const {
    const auto it = alarms_.find(code);
    return it == alarms_.end() ? "alarm " + hex(code) + " (not in the profile)" : it->second;
  }

  [[noreturn]] void throw_alarm(Deadline deadline, const char* during) {
    const int code = read(map().alarm_code, "read alarm", deadline);
    {
      std::lock_guard lock(mutex_);
      alarm_active_ = true;
      detail_ = "drive alarm " + hex(code) + ": " + alarm_text(code);
    }
    throw DeviceError(name(), DeviceErrorKind::alarm, std::string(during) + ": drive alarm " + hex(code) + ": " + alarm_text(code), code);
  }

  bool try_quick_stop() {
    try {
      write(map().command, kQuickStop, "quick stop", drivers::deadline_in(kQuickStopBudget));
      return true;
    } catch (const std::exception&) {
      return false;
    }
  }

  void stop_abandoned_move(Deadline deadline) {
    {
      std::lock_guard lock(mutex_);
      if (!abandoned_move_) return;
    }
    write(map().command, kQuickStop, "quick stop of the move abandoned on a lost link", deadline);
    std::lock_guard lock(mutex_);
    abandoned_move_ = false;
  }

  std::shared_ptr<InProcessCell> cell_;
  InProcessLink& link_;
  SimulatedAxis& drive_;
  InProcessAxisOptions options_;
  drivers::AxisKind kind_;
  std::map<int, std::string> alarms_;
  std::uint32_t pulses_per_revolution_ = 0;
  double pulses_per_unit_ = 1.0;
  int direction_ = 1;

  mutable std::mutex mutex_;
  bool connected_ = false;
  std::uint64_t generation_ = 0;
  std::string configuration_error_;
  bool homing_required_ = false;
  bool abandoned_move_ = false;
  bool alarm_active_ = false;
  bool link_failed_ = false;
  std::string detail_;
  std::optional<Move> move_;
  std::atomic<std::uint64_t> stop_generation_{0};
  MoveId next_move_id_ = 1;
};

}  // namespace

std::unique_ptr<drivers::Axis> make_in_process_axis(const std::string& name, std::shared_ptr<InProcessCell> cell,
                                                    InProcessLink& link, bool turntable,
                                                    const InProcessAxisOptions& options) {
  return std::make_unique<InProcessAxis>(name, std::move(cell), link, turntable, options);
}

}  // namespace scancell::simulators
