#include "simulators/simulated_axis.h"

#include <cmath>
#include <stdexcept>

namespace scancell::simulators {

void AxisOptions::Check() const {
  auto require = [this](bool condition, const char* field) {
    if (!condition) throw std::invalid_argument("axis '" + name + "': bad " + field);
  };
  require(pulses_per_revolution > 0, "pulses_per_revolution (must be > 0)");
  require(max_rpm > 0 && std::isfinite(max_rpm), "max_rpm (must be > 0)");
  require(std::isfinite(home_switch_pulses), "home_switch_pulses");
  require(homing_rpm > 0, "homing_rpm (must be > 0)");
  require(homing_ramp_ms_per_1000rpm > 0, "homing_ramp_ms_per_1000rpm (must be > 0)");
  require(quick_stop_ms_per_1000rpm > 0, "quick_stop_ms_per_1000rpm (must be > 0)");
  require(std::isfinite(start_latency_s) && start_latency_s >= 0 && start_latency_s <= 1.0, "start_latency_s (0..1 s)");
}

SimulatedAxis::SimulatedAxis(const AxisOptions& options, const AxisRegisterMap& map)
    : options_(options), map_(map), pulses_per_revolution_(options.pulses_per_revolution) {
  options_.Check();
  homed_ = options_.homed_at_power_on;
}

double SimulatedAxis::pulses_per_s2(double ms_per_1000rpm) const {
  // 1000 rpm in ms_per_1000rpm milliseconds.
  const double pulses_per_s_at_1000rpm = 1000.0 / 60.0 * pulses_per_revolution_;
  return pulses_per_s_at_1000rpm / (std::max(ms_per_1000rpm, 1.0) * 1e-3);
}

double SimulatedAxis::motor_position_locked(double world_s) const {
  if (!motion_) return rest_motor_pulses_;
  // Before the first step (start latency) the motor is where the trigger found it.
  return motion_->from_pulses +
         motion_->direction * motion_->profile.position_at(std::max(0.0, world_s - motion_->start_s));
}

void SimulatedAxis::advance_locked(double world_s) {
  if (!motion_ || world_s < motion_->start_s + motion_->profile.duration_s()) return;
  rest_motor_pulses_ = motor_position_locked(world_s);
  if (motion_->kind == MotionKind::kHome && !motion_->profile.stopped()) {
    // At the home switch: the drive's zero is here.
    zero_offset_pulses_ = rest_motor_pulses_;
    homed_ = true;
  }
  done_ = true;
  motion_.reset();
}

void SimulatedAxis::start_motion_locked(MotionKind kind, double target_motor_pulses, double rpm, double accel_ms,
                                        double decel_ms, double world_s) {
  const double from = motor_position_locked(world_s);
  const double pulses_per_s = std::min(rpm, options_.max_rpm) / 60.0 * pulses_per_revolution_;
  const bool done_before = done_ && !motion_;
  done_ = false;
  if (pulses_per_s <= 0.0) {
    // Velocity 0: the drive accepts the trigger and does not move.
    motion_.reset();
    rest_motor_pulses_ = from;
    return;
  }
  Motion motion;
  motion.kind = kind;
  motion.start_s = world_s + options_.start_latency_s;
  motion.done_before = done_before;
  motion.from_pulses = from;
  motion.direction = target_motor_pulses >= from ? 1.0 : -1.0;
  motion.profile = TrapezoidProfile(std::abs(target_motor_pulses - from), pulses_per_s, pulses_per_s2(accel_ms),
                                    pulses_per_s2(decel_ms));
  motion_ = motion;
}

void SimulatedAxis::run_pr0_locked(double world_s) {
  const double feedback = motor_position_locked(world_s) - zero_offset_pulses_;
  double target_feedback = 0.0;
  switch (pr0_mode_) {
    case 0x01:
      target_feedback = pr0_target_;
      break;
    case 0x41:
      target_feedback = feedback + pr0_target_;
      break;
    case 0x02:
      // Velocity mode: run until stopped, in the target's direction (a long way).
      target_feedback = feedback + (pr0_target_ < 0 ? -1e12 : 1e12);
      break;
    default:
      return;
  }
  start_motion_locked(MotionKind::kMove, target_feedback + zero_offset_pulses_, pr0_velocity_rpm_, pr0_acceleration_,
                      pr0_deceleration_, world_s);
}

std::uint16_t SimulatedAxis::status_locked(double world_s) const {
  std::uint16_t status = 0;
  if (alarm_code_ != 0)
    status |= kAxisStatusFault;
  else
    status |= kAxisStatusEnabled;
  // Between the trigger and the first step the drive still shows its old state (the stale "done").
  const bool pending = motion_.has_value() && world_s < motion_->start_s;
  const bool is_running = motion_.has_value() && !pending && world_s < motion_->start_s + motion_->profile.duration_s();
  if (is_running) status |= kAxisStatusRunning;
  if ((pending ? motion_->done_before : done_ && !is_running) && alarm_code_ == 0) status |= kAxisStatusDone;
  if (homed_) status |= kAxisStatusHomed;
  return status;
}

std::optional<std::uint16_t> SimulatedAxis::read_register(std::uint16_t address, double world_s) {
  std::lock_guard lock(mutex_);
  advance_locked(world_s);
  const auto high = [](std::int64_t value) {
    return static_cast<std::uint16_t>((static_cast<std::uint32_t>(value) >> 16) & 0xFFFF);
  };
  const auto low = [](std::int64_t value) {
    return static_cast<std::uint16_t>(static_cast<std::uint32_t>(value) & 0xFFFF);
  };
  const auto feedback = static_cast<std::int32_t>(std::llround(motor_position_locked(world_s) - zero_offset_pulses_));
  if (address == map_.pulses_per_revolution) return high(pulses_per_revolution_);
  if (address == map_.pulses_per_revolution + 1) return low(pulses_per_revolution_);
  if (address == map_.pr0_mode) return pr0_mode_;
  if (address == map_.pr0_target) return pr0_target_high_;
  if (address == map_.pr0_target + 1) return pr0_target_low_;
  if (address == map_.pr0_velocity_rpm) return pr0_velocity_rpm_;
  if (address == map_.pr0_acceleration) return pr0_acceleration_;
  if (address == map_.pr0_deceleration) return pr0_deceleration_;
  if (address == map_.command) return last_command_;
  if (address == map_.feedback_position) return high(feedback);
  if (address == map_.feedback_position + 1) return low(feedback);
  if (address == map_.motion_status) return status_locked(world_s);
  if (address == map_.alarm_code) return alarm_code_;
  if (address == map_.control_word) return control_word_;
  return std::nullopt;
}

int SimulatedAxis::check_write(std::uint16_t address) const {
  for (std::uint16_t writable :
       {map_.pulses_per_revolution, static_cast<std::uint16_t>(map_.pulses_per_revolution + 1), map_.pr0_mode,
        map_.pr0_target, static_cast<std::uint16_t>(map_.pr0_target + 1), map_.pr0_velocity_rpm, map_.pr0_acceleration,
        map_.pr0_deceleration, map_.command, map_.control_word}) {
    if (address == writable) return 0;
  }
  return kModbusIllegalDataAddress;
}

int SimulatedAxis::write_register(std::uint16_t address, std::uint16_t value, double world_s) {
  if (const int problem = check_write(address)) return problem;
  std::lock_guard lock(mutex_);
  advance_locked(world_s);
  if (address == map_.pulses_per_revolution) {
    pulses_per_revolution_ = (pulses_per_revolution_ & 0xFFFFu) | (static_cast<std::uint32_t>(value) << 16);
  } else if (address == map_.pulses_per_revolution + 1) {
    pulses_per_revolution_ = (pulses_per_revolution_ & 0xFFFF0000u) | value;
  } else if (address == map_.pr0_mode) {
    if (value != 0x01 && value != 0x41 && value != 0x02) return kModbusIllegalDataValue;
    pr0_mode_ = value;
  } else if (address == map_.pr0_target) {
    pr0_target_high_ = value;
  } else if (address == map_.pr0_target + 1) {
    pr0_target_low_ = value;
  } else if (address == map_.pr0_velocity_rpm) {
    pr0_velocity_rpm_ = value;
  } else if (address == map_.pr0_acceleration) {
    pr0_acceleration_ = value;
  } else if (address == map_.pr0_deceleration) {
    pr0_deceleration_ = value;
  } else if (address == map_.control_word) {
    control_word_ = value;
    if (value == 0x1111) alarm_code_ = 0;
  } else if (address == map_.command) {
    pr0_target_ = static_cast<std::int32_t>((static_cast<std::uint32_t>(pr0_target_high_) << 16) | pr0_target_low_);
    if (value == 0x10) {
      last_command_ = value;
      if (alarm_code_ == 0) run_pr0_locked(world_s);  // a faulted drive ignores triggers
    } else if (value > 0x10 && value <= 0x1F) {
      return kModbusIllegalDataValue;  // only PR0 is configured in this profile
    } else if (value == 0x20) {
      last_command_ = value;
      if (alarm_code_ == 0) {
        homed_ = false;
        start_motion_locked(MotionKind::kHome, options_.home_switch_pulses, options_.homing_rpm,
                            options_.homing_ramp_ms_per_1000rpm, options_.homing_ramp_ms_per_1000rpm, world_s);
      }
    } else if (value == 0x21) {
      last_command_ = value;
      if (!motion_) zero_offset_pulses_ = rest_motor_pulses_;
    } else if (value == 0x40) {
      last_command_ = value;
      if (motion_) {
        // Quick stop: decelerate with the quick-stop ramp from here (a move not yet started: stays put).
        const double pulses_per_s =
            world_s < motion_->start_s ? 0.0 : motion_->profile.speed_at(world_s - motion_->start_s);
        const double from = motor_position_locked(world_s);
        const double direction = motion_->direction;
        Motion stopping;
        stopping.kind = MotionKind::kMove;
        stopping.start_s = world_s;
        stopping.from_pulses = from;
        stopping.direction = direction;
        const double decel = pulses_per_s2(options_.quick_stop_ms_per_1000rpm);
        stopping.profile = TrapezoidProfile::deceleration_from(pulses_per_s, decel);
        motion_ = stopping;
        if (pulses_per_s <= 0.0) {
          rest_motor_pulses_ = from;
          motion_.reset();
        }
      }
      done_ = true;
    } else {
      return kModbusIllegalDataValue;
    }
  }
  return 0;
}

int SimulatedAxis::read_registers(std::uint16_t address, int count, std::uint16_t* words, double world_s) {
  // 125: the most one FC03 request may ask for (Modbus application protocol 6.3).
  if (count < 1 || count > 125 || address + count > 0x10000) return kModbusIllegalDataValue;
  for (int i = 0; i < count; ++i) {
    const auto value = read_register(static_cast<std::uint16_t>(address + i), world_s);
    if (!value) return kModbusIllegalDataAddress;
    words[i] = *value;
  }
  return 0;
}

int SimulatedAxis::write_registers(std::uint16_t address, int count, const std::uint16_t* words, double world_s) {
  // 123: the most one FC16 request may carry (Modbus application protocol 6.12).
  if (count < 1 || count > 123 || address + count > 0x10000) return kModbusIllegalDataValue;
  for (int i = 0; i < count; ++i) {
    if (const int problem = check_write(static_cast<std::uint16_t>(address + i))) return problem;
  }
  for (int i = 0; i < count; ++i) {
    if (const int problem = write_register(static_cast<std::uint16_t>(address + i), words[i], world_s)) return problem;
  }
  return 0;
}

double SimulatedAxis::motor_position_pulses(double world_s) {
  std::lock_guard lock(mutex_);
  advance_locked(world_s);
  return motor_position_locked(world_s);
}

double SimulatedAxis::feedback_pulses(double world_s) {
  std::lock_guard lock(mutex_);
  advance_locked(world_s);
  return motor_position_locked(world_s) - zero_offset_pulses_;
}

double SimulatedAxis::zero_offset_pulses() {
  std::lock_guard lock(mutex_);
  return zero_offset_pulses_;
}

std::uint16_t SimulatedAxis::status_bits(double world_s) {
  std::lock_guard lock(mutex_);
  advance_locked(world_s);
  return status_locked(world_s);
}

bool SimulatedAxis::running(double world_s) { return (status_bits(world_s) & kAxisStatusRunning) != 0; }

void SimulatedAxis::raise_alarm(std::uint16_t alarm_code, double world_s) {
  std::lock_guard lock(mutex_);
  advance_locked(world_s);
  alarm_code_ = alarm_code;
  if (alarm_code == 0) return;
  // The drive trips: the motor stops where it is, the move is not done.
  rest_motor_pulses_ = motor_position_locked(world_s);
  motion_.reset();
  done_ = false;
  if (options_.alarm_clears_homed) homed_ = false;
}

void SimulatedAxis::power_cycle(double world_s) {
  std::lock_guard lock(mutex_);
  advance_locked(world_s);
  rest_motor_pulses_ = motor_position_locked(world_s);  // unpowered, the motor stops where it is
  motion_.reset();
  alarm_code_ = 0;
  control_word_ = 0;
  last_command_ = 0;
  pr0_mode_ = 0x01;
  pr0_target_ = 0;
  pr0_target_high_ = pr0_target_low_ = 0;
  pulses_per_revolution_ = options_.pulses_per_revolution;
  done_ = true;  // set at power-on (modbus-axis.md)
  homed_ = options_.homed_at_power_on;
  // An incremental drive counts from 0 where it powers on; an absolute one keeps its zero.
  if (!options_.homed_at_power_on) zero_offset_pulses_ = rest_motor_pulses_;
}

std::uint16_t SimulatedAxis::alarm_code() {
  std::lock_guard lock(mutex_);
  return alarm_code_;
}

}  // namespace scancell::simulators
