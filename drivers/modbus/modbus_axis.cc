#include "drivers/modbus/modbus_axis.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <thread>

#include <nlohmann/json.hpp>

#include "base/settings_reader.h"
#include "drivers/device_error.h"
#include "drivers/modbus/libmodbus_bus.h"

namespace scancell::drivers::modbus {
namespace {

using namespace std::chrono_literals;

// The budget of the best-effort quick stop sent when a move fails, and of opening the link at connect.
constexpr auto kQuickStopBudget = 500ms;
// Moves and homing end within 1.5× the trapezoid's time plus this (modbus-axis.md).
constexpr double kMoveDeadlineFactor = 1.5;
constexpr double kMoveDeadlineSlack_s = 1.0;

const char* exception_name(int code) {
  switch (code) {
    case 1:
      return "illegal function";
    case 2:
      return "illegal data address";
    case 3:
      return "illegal data value";
    case 4:
      return "slave device failure";
    case 5:
      return "acknowledge";
    case 6:
      return "slave device busy";
    case 7:
      return "negative acknowledge";
    case 8:
      return "memory parity error";
    case 10:
      return "gateway path unavailable";
    case 11:
      return "gateway target device failed to respond";
  }
  return "unknown exception";
}

std::string hex(long long value) {
  char text[32];
  std::snprintf(text, sizeof text, "0x%04llX", value);
  return text;
}

}  // namespace

namespace {
void require(bool condition, const std::string& message) {
  if (!condition) throw std::invalid_argument(message);
}
}  // namespace

void ModbusAxisOptions::Check() const {
  require(transport == "tcp" || transport == "rtu", "'transport' must be \"tcp\" or \"rtu\"");
  if (transport == "tcp") require(!host.empty(), "'host' is required for transport tcp");
  if (transport == "rtu") {
    require(!device.empty(), "'device' is required for transport rtu");
    require(parity == 'N' || parity == 'E' || parity == 'O', "'parity' must be \"N\", \"E\" or \"O\"");
    require(data_bits >= 5 && data_bits <= 8, "'data_bits' must be 5..8");
    require(stop_bits == 1 || stop_bits == 2, "'stop_bits' must be 1 or 2");
    require(baud > 0, "'baud' must be > 0");
  }
  check_axis();
}

void ModbusAxisOptions::check_axis() const {
  require(pulses_per_revolution > 0, "'pulses_per_revolution' must be > 0");
  require(std::isfinite(gear_ratio) && gear_ratio > 0.0, "'gear_ratio' must be > 0");
  require(std::isfinite(lead_mm) && lead_mm > 0.0, "'lead_mm' must be > 0");
  require(direction == 1 || direction == -1, "'direction' must be +1 or -1");
  require(tolerance_pulses >= 0, "'tolerance_pulses' must be >= 0");
  require(start_timeout_ms > 0 && response_timeout_ms > 0 && poll_interval_ms > 0, "timeouts must be > 0");
  require(keepalive_interval_ms >= 0, "'keepalive_interval_ms' must be >= 0 (0: no keep-alive poll)");
  require(retries >= 0 && busy_retries >= 0 && busy_retry_delay_ms >= 0, "retries must be >= 0");
  require(acceleration_ms_per_1000_rpm > 0 && deceleration_ms_per_1000_rpm > 0, "ramps must be > 0 ms");
  require(std::isfinite(max_speed) && max_speed > 0.0, "'max_speed' must be > 0");
  if (min_position && max_position)
    require(*min_position < *max_position, "'min_position' must be below 'max_position'");
  profile.Check();
}

ModbusAxisOptions ModbusAxisOptions::from_json(const nlohmann::json& settings) {
  ModbusAxisOptions options;
  base::SettingsReader reader(settings);
  reader.text("transport", options.transport);
  reader.text("host", options.host);
  reader.port("port", options.port);
  reader.text("device", options.device);
  reader.integer("baud", options.baud, 1, 10000000);
  std::string parity(1, options.parity);
  reader.text("parity", parity);
  if (parity.size() != 1) throw std::invalid_argument("'parity' must be \"N\", \"E\" or \"O\"");
  options.parity = parity[0];
  reader.integer("data_bits", options.data_bits, 5, 8);
  reader.integer("stop_bits", options.stop_bits, 1, 2);
  if (const auto* profile = reader.raw("profile")) {
    options.profile = profile->is_string() ? builtin_profile(profile->get<std::string>()) : profile_from_json(*profile);
  }
  int unit_id = options.profile.unit_id;
  reader.integer("unit_id", unit_id, 1, 247);
  options.profile.unit_id = unit_id;
  std::string kind = options.kind == AxisKind::rotary ? "rotary" : "linear";
  reader.text("kind", kind);
  if (kind != "rotary" && kind != "linear") throw std::invalid_argument("'kind' must be \"rotary\" or \"linear\"");
  options.kind = kind == "rotary" ? AxisKind::rotary : AxisKind::linear;
  reader.integer("pulses_per_revolution", options.pulses_per_revolution, 1, 100000000);
  reader.number("gear_ratio", options.gear_ratio, 1e-6, 1e6);
  reader.number("lead_mm", options.lead_mm, 1e-6, 1e6);
  reader.integer("direction", options.direction, -1, 1);
  int zero = static_cast<int>(options.zero_position_pulses);
  reader.integer("zero_position_pulses", zero, std::numeric_limits<std::int32_t>::min(),
                 std::numeric_limits<std::int32_t>::max());
  options.zero_position_pulses = zero;
  reader.integer("tolerance_pulses", options.tolerance_pulses, 0, 1000000);
  reader.integer("start_timeout_ms", options.start_timeout_ms, 1, 60000);
  reader.integer("response_timeout_ms", options.response_timeout_ms, 1, 60000);
  reader.integer("retries", options.retries, 0, 100);
  reader.integer("busy_retries", options.busy_retries, 0, 100);
  reader.integer("busy_retry_delay_ms", options.busy_retry_delay_ms, 0, 60000);
  reader.integer("poll_interval_ms", options.poll_interval_ms, 1, 10000);
  reader.integer("keepalive_interval_ms", options.keepalive_interval_ms, 0, 600000);
  reader.integer("acceleration_ms_per_1000_rpm", options.acceleration_ms_per_1000_rpm, 1, 65535);
  reader.integer("deceleration_ms_per_1000_rpm", options.deceleration_ms_per_1000_rpm, 1, 65535);
  reader.number("max_speed", options.max_speed, 1e-9, 1e9);
  double limit = 0.0;
  if (reader.raw("min_position")) {
    reader.number("min_position", limit, -1e12, 1e12);
    options.min_position = limit;
  }
  if (reader.raw("max_position")) {
    reader.number("max_position", limit, -1e12, 1e12);
    options.max_position = limit;
  }
  reader.refuse_unknown();
  options.Check();
  return options;
}

namespace {
LibmodbusBusOptions link_of(const ModbusAxisOptions& options) {
  options.Check();
  return {options.transport, options.host,   options.port,      options.device,
          options.baud,      options.parity, options.data_bits, options.stop_bits};
}
}  // namespace

ModbusAxis::ModbusAxis(std::string name, ModbusAxisOptions options)
    : ModbusAxis(std::move(name), options, std::make_unique<LibmodbusBus>(link_of(options))) {}

ModbusAxis::ModbusAxis(std::string name, ModbusAxisOptions options, std::unique_ptr<RegisterBus> bus)
    : Axis(std::move(name)), options_(std::move(options)), bus_(std::move(bus)) {
  options_.check_axis();
  if (!bus_) throw std::invalid_argument("ModbusAxis '" + this->name() + "': no register bus");
  if (options_.keepalive_interval_ms > 0) keepalive_thread_ = std::thread([this] { keepalive_loop(); });
}

ModbusAxis::~ModbusAxis() {
  {
    std::lock_guard lock(state_mutex_);
    stopping_ = true;
  }
  keepalive_wake_.notify_all();
  if (keepalive_thread_.joinable()) keepalive_thread_.join();
  disconnect();
}

void ModbusAxis::keepalive_loop() {
  const auto interval = std::chrono::milliseconds(options_.keepalive_interval_ms);
  std::unique_lock lock(state_mutex_);
  while (!stopping_) {
    // A quarter of the interval: an idle axis is polled within 1.25 intervals of its last request.
    keepalive_wake_.wait_for(lock, interval / 4, [&] { return stopping_; });
    if (stopping_) return;
    const bool idle = connected_ && !(move_ && !move_->finished);
    const auto since_request = HostClock::now().time_since_epoch() - std::chrono::nanoseconds(last_request_ns_.load());
    if (!idle || since_request < interval) continue;
    lock.unlock();
    std::string failure;
    try {
      const Deadline deadline =
          deadline_in(std::chrono::milliseconds(options_.response_timeout_ms * (options_.retries + 2)));
      // A move abandoned on a lost link is stopped as soon as the link is back, before anything else: the
      // poll may be the first request to get through.
      stop_abandoned_move(deadline);
      read_drive(deadline);
    } catch (const DeviceError& error) {
      failure = error.what();
    } catch (const std::exception& error) {
      failure = error.what();
    }
    lock.lock();
    // Whatever kind the failure was (no reply from a powered-off drive, a refused connection, a reply that
    // does not parse), the axis is not usable: fault until a request gets through again.
    if (!failure.empty() && connected_) link_failure_ = "keep-alive: " + failure;
  }
}

void ModbusAxis::require_homing_locked(const std::string& why) {
  if (homing_required_) return;  // the first reason is the one to show
  homing_required_ = true;
  homing_reason_ = why;
  detail_ = "homing required: " + why;  // devices.status shows it (state stays ready: it is not a fault)
}

void ModbusAxis::observe_locked(const DriveState& drive, bool moving) {
  const AxisProfile& profile = options_.profile;
  const bool fault = bit(drive.status_bits, profile.fault_bit);
  const bool running = bit(drive.status_bits, profile.running_bit);
  alarm_active_ = fault;  // what the drive says now (an alarm raised at rest, or gone with a power cycle)
  if (fault) alarm_seen_ = true;
  if (profile.homed_bit >= 0 && !bit(drive.status_bits, profile.homed_bit)) {
    require_homing_locked(fault ? "the drive lost its home in an alarm: home the axis before moving"
                                : "the drive reports itself not homed (never homed, or its home was lost in a power "
                                  "cycle or an alarm): home the axis before moving");
  }
  if (profile.homed_bit < 0 && alarm_seen_) {
    require_homing_locked(
        "an alarm was seen and the profile has no homed bit to confirm the home survived: home "
        "the axis before moving");
  }
  // A drive at rest whose position changed since the last read at rest (a power cycle restarts its count at
  // 0, or something else moved it) no longer matches the cell's zero. Only reads with no motion of ours
  // outstanding count: after a trigger or a stop the drive may show its old state for a start latency
  // (the stale "done") and then move, so until start_timeout_ms has passed at rest, or the move was seen
  // to end at its target, a read is not a reference.
  if (moving || running) return;
  if (motion_outstanding_) {
    if (HostClock::now() - last_motion_command_ < std::chrono::milliseconds(options_.start_timeout_ms)) return;
    motion_outstanding_ = false;
    last_feedback_ = drive.feedback;
    return;
  }
  if (last_feedback_ && std::llabs(drive.feedback - *last_feedback_) > options_.tolerance_pulses) {
    require_homing_locked("the drive's position changed from " + std::to_string(*last_feedback_) + " to " +
                          std::to_string(drive.feedback) +
                          " pulses while no move ran (a power cycle restarts it at 0): home the axis before moving");
  }
  last_feedback_ = drive.feedback;
}

void ModbusAxis::motion_commanded() {
  std::lock_guard lock(state_mutex_);
  motion_outstanding_ = true;
  last_motion_command_ = HostClock::now();
  last_feedback_.reset();
}

void ModbusAxis::settled_at_locked(std::int64_t feedback) {
  motion_outstanding_ = false;
  last_feedback_ = feedback;
}

// --- conversions -----------------------------------------------------------------------------------------

double ModbusAxis::motor_rpm_from_speed(double speed) const {
  const double motor_rev_per_s =
      options_.kind == AxisKind::rotary ? speed / 360.0 * options_.gear_ratio : speed / options_.lead_mm;
  return motor_rev_per_s * 60.0;
}

std::int64_t ModbusAxis::pulses_from_position(double position) const {
  const double motor_revolutions =
      options_.kind == AxisKind::rotary ? position / 360.0 * options_.gear_ratio : position / options_.lead_mm;
  return options_.zero_position_pulses +
         options_.direction * std::llround(motor_revolutions * options_.pulses_per_revolution);
}

double ModbusAxis::position_from_pulses(std::int64_t pulses) const {
  const double motor_revolutions = static_cast<double>(options_.direction * (pulses - options_.zero_position_pulses)) /
                                   options_.pulses_per_revolution;
  return options_.kind == AxisKind::rotary ? motor_revolutions / options_.gear_ratio * 360.0
                                           : motor_revolutions * options_.lead_mm;
}

double ModbusAxis::trapezoid_time_s(std::int64_t pulses, double rpm) const {
  const double distance_rev = std::abs(static_cast<double>(pulses)) / options_.pulses_per_revolution;
  const double speed_rev_s = rpm / 60.0;
  // The drive's ramps: the time to change speed by 1000 rpm.
  const double accel_rev_s2 = (1000.0 / 60.0) / (options_.acceleration_ms_per_1000_rpm / 1000.0);
  const double decel_rev_s2 = (1000.0 / 60.0) / (options_.deceleration_ms_per_1000_rpm / 1000.0);
  const double ramp_distance = speed_rev_s * speed_rev_s / 2.0 * (1.0 / accel_rev_s2 + 1.0 / decel_rev_s2);
  if (distance_rev >= ramp_distance) {
    return distance_rev / speed_rev_s + speed_rev_s / (2.0 * accel_rev_s2) + speed_rev_s / (2.0 * decel_rev_s2);
  }
  // Triangular profile: the top speed is never reached.
  return std::sqrt(2.0 * distance_rev * (accel_rev_s2 + decel_rev_s2) / (accel_rev_s2 * decel_rev_s2));
}

// --- the link --------------------------------------------------------------------------------------------

void ModbusAxis::open_link(Deadline deadline) {
  const BusResult opened = bus_->open(options_.profile.unit_id, deadline);
  if (!opened.ok()) throw DeviceError(name(), DeviceErrorKind::link_lost, opened.message);
}

template <typename Call>
int ModbusAxis::request(const char* what, Deadline deadline, Call&& call) {
  std::lock_guard lock(link_mutex_);
  last_request_ns_ = std::chrono::duration_cast<std::chrono::nanoseconds>(HostClock::now().time_since_epoch()).count();
  int link_attempts = 0;
  int busy_attempts = 0;
  std::string last_failure = "no attempt before the deadline";
  DeviceErrorKind last_kind = DeviceErrorKind::timeout;
  // A failure on a lost link is remembered (state() shows fault) until a request gets through.
  auto fail = [&](DeviceErrorKind kind, const std::string& message, int code = 0) -> DeviceError {
    std::lock_guard state_lock(state_mutex_);
    if (kind == DeviceErrorKind::link_lost) link_failure_ = message;
    return DeviceError(name(), kind, message, code);
  };
  for (;;) {
    if (HostClock::now() >= deadline) {
      throw fail(last_kind == DeviceErrorKind::link_lost ? last_kind : DeviceErrorKind::timeout,
                 std::string(what) + ": deadline passed (" + last_failure + ")");
    }
    if (!bus_->is_open()) {
      const BusResult opened =
          bus_->open(options_.profile.unit_id,
                     std::min(deadline, deadline_in(std::chrono::milliseconds(options_.response_timeout_ms * 5))));
      if (!opened.ok()) {
        last_failure = opened.message;
        last_kind = DeviceErrorKind::link_lost;
        if (++link_attempts > options_.retries)
          throw fail(DeviceErrorKind::link_lost, std::string(what) + ": " + last_failure);
        std::this_thread::sleep_for(
            std::min<std::chrono::nanoseconds>(std::chrono::milliseconds(options_.response_timeout_ms),
                                               std::max<std::chrono::nanoseconds>(deadline - HostClock::now(), 0ns)));
        continue;
      }
    }
    const auto timeout = std::max<std::chrono::nanoseconds>(
        std::min<std::chrono::nanoseconds>(std::chrono::milliseconds(options_.response_timeout_ms),
                                           deadline - HostClock::now()),
        1ms);
    const BusResult result = call(*bus_, timeout);
    if (result.ok()) {
      std::lock_guard state_lock(state_mutex_);
      link_failure_.clear();
      return 0;
    }
    if (result.outcome == BusOutcome::exception) {
      const int code = result.exception_code;
      if (code == 6 && busy_attempts++ < options_.busy_retries) {
        std::this_thread::sleep_for(std::chrono::milliseconds(options_.busy_retry_delay_ms));
        continue;
      }
      throw fail(DeviceErrorKind::refused,
                 std::string(what) + ": Modbus exception " + hex(code) + " (" + exception_name(code) + ")", code);
    }
    last_failure = result.message;
    switch (result.outcome) {
      case BusOutcome::timeout:
        last_kind = DeviceErrorKind::timeout;
        bus_->discard_late_replies();  // a late reply must not be taken for the next request's
        break;
      case BusOutcome::corrupt:
        last_kind = DeviceErrorKind::protocol;
        bus_->flush();
        break;
      default:
        last_kind = DeviceErrorKind::link_lost;
        bus_->close();  // reopened on the next attempt
        break;
    }
    if (++link_attempts > options_.retries) {
      throw fail(last_kind,
                 std::string(what) + ": " + last_failure + " (after " + std::to_string(options_.retries) + " retries)");
    }
  }
}

std::uint32_t ModbusAxis::read_value(const RegisterField& field, const char* what, Deadline deadline) {
  std::uint16_t words[2] = {0, 0};
  // One FC03 for both words of a 32-bit value, so the two halves belong together.
  request(what, deadline, [&](RegisterBus& bus, std::chrono::nanoseconds timeout) {
    return bus.read_registers(field.address, field.words, words, timeout);
  });
  return field.words == 2 ? join_words(words[0], words[1], options_.profile.word_order) : words[0];
}

void ModbusAxis::write_value(const RegisterField& field, std::int64_t value, const char* what, Deadline deadline) {
  if (field.words == 1) {
    if (value < -32768 || value > 0xFFFF)
      throw DeviceError(name(), DeviceErrorKind::refused,
                        std::string(what) + ": value " + std::to_string(value) + " does not fit 16 bits");
    const auto word = static_cast<std::uint16_t>(value);
    request(what, deadline, [&](RegisterBus& bus, std::chrono::nanoseconds timeout) {
      return bus.write_register(field.address, word, timeout);
    });
    return;
  }
  if (value < std::numeric_limits<std::int32_t>::min() || value > std::numeric_limits<std::uint32_t>::max()) {
    throw DeviceError(name(), DeviceErrorKind::refused,
                      std::string(what) + ": value " + std::to_string(value) + " does not fit 32 bits");
  }
  std::uint16_t words[2];
  split_words(static_cast<std::uint32_t>(value), options_.profile.word_order, words[0], words[1]);
  // One FC16 from the first word, never two FC06 for one value (modbus-axis.md).
  request(what, deadline, [&](RegisterBus& bus, std::chrono::nanoseconds timeout) {
    return bus.write_registers(field.address, 2, words, timeout);
  });
}

void ModbusAxis::run_command(const std::vector<RegisterWrite>& writes, const char* what, Deadline deadline) {
  for (const RegisterWrite& write : writes) write_value(write.field, write.value, what, deadline);
}

ModbusAxis::DriveState ModbusAxis::read_drive(Deadline deadline, bool position_may_change) {
  DriveState drive;
  drive.status_bits = read_value(options_.profile.status, "read status", deadline);
  drive.feedback = to_signed(read_value(options_.profile.feedback, "read feedback position", deadline));
  std::lock_guard lock(state_mutex_);
  observe_locked(drive, position_may_change);
  return drive;
}

std::string ModbusAxis::alarm_text(int code) const {
  auto it = options_.profile.alarms.find(code);
  return it != options_.profile.alarms.end() ? it->second : "alarm " + hex(code) + " (not in the profile)";
}

void ModbusAxis::throw_alarm(Deadline deadline, const char* during) {
  int code = 0;
  if (options_.profile.alarm.present()) {
    try {
      code = static_cast<int>(
          read_value(options_.profile.alarm, "read alarm", std::max(deadline, deadline_in(kQuickStopBudget))));
    } catch (const DeviceError&) {
      // Report the alarm without its code rather than not at all.
    }
  }
  const std::string meaning = code ? alarm_text(code) : "alarm (code not readable)";
  {
    std::lock_guard lock(state_mutex_);
    alarm_active_ = true;
    detail_ = "drive alarm " + hex(code) + ": " + meaning;
  }
  throw DeviceError(name(), DeviceErrorKind::alarm, std::string(during) + ": drive alarm " + hex(code) + ": " + meaning,
                    code);
}

bool ModbusAxis::try_quick_stop() {
  motion_commanded();  // the drive decelerates from wherever it was
  try {
    run_command(options_.profile.quick_stop, "quick stop", deadline_in(kQuickStopBudget));
    return true;
  } catch (const std::exception&) {
    // The link may be what failed: stop_abandoned_move() sends it again once the link is back.
    return false;
  }
}

void ModbusAxis::stop_abandoned_move(Deadline deadline) {
  {
    std::lock_guard lock(state_mutex_);
    if (!abandoned_move_) return;
  }
  motion_commanded();
  run_command(options_.profile.quick_stop, "quick stop of the move abandoned on a lost link", deadline);
  std::lock_guard lock(state_mutex_);
  abandoned_move_ = false;
}

void ModbusAxis::check_connection_and_config() const {
  std::lock_guard lock(state_mutex_);
  if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, "not connected");
  if (!configuration_error_.empty()) throw DeviceError(name(), DeviceErrorKind::configuration, configuration_error_);
}

// --- Device ----------------------------------------------------------------------------------------------

void ModbusAxis::connect(Deadline deadline) {
  {
    std::lock_guard lock(link_mutex_);
    open_link(deadline);
  }
  // A move abandoned on a lost link is stopped as soon as the link is back, before anything else.
  stop_abandoned_move(deadline);
  std::string mismatch;
  if (options_.profile.pulses_per_revolution.present()) {
    const std::uint32_t drive_ppr =
        read_value(options_.profile.pulses_per_revolution, "read pulses per revolution", deadline);
    if (drive_ppr != static_cast<std::uint32_t>(options_.pulses_per_revolution)) {
      mismatch = "the drive has " + std::to_string(drive_ppr) + " pulses per revolution, config says " +
                 std::to_string(options_.pulses_per_revolution) + ": every move is refused until they agree";
    }
  }
  // Compared with the last position read before the link went (the re-home rule, (b)).
  const DriveState drive = read_drive(deadline);
  std::lock_guard lock(state_mutex_);
  connected_ = true;
  configuration_error_ = mismatch;
  link_failure_.clear();
  detail_ = mismatch.empty() ? options_.profile.name + " drive at " + bus_->where() : mismatch;
  alarm_active_ = bit(drive.status_bits, options_.profile.fault_bit);
  if (alarm_active_)
    detail_ = "drive in alarm at connect";
  else if (homing_required_)
    detail_ = "homing required: " + homing_reason_;
}

void ModbusAxis::disconnect() {
  bool moving = false;
  {
    std::lock_guard lock(state_mutex_);
    moving = connected_ && move_ && !move_->finished && move_->triggered_at_all;
    connected_ = false;
  }
  // A move nobody will wait for any more is stopped (best effort, bounded by kQuickStopBudget).
  if (moving) try_quick_stop();
  std::lock_guard lock(link_mutex_);
  bus_->close();
}

DeviceState ModbusAxis::state() const {
  std::lock_guard lock(state_mutex_);
  if (!connected_) return DeviceState::disconnected;
  if (!configuration_error_.empty() || alarm_active_ || !link_failure_.empty()) return DeviceState::fault;
  if (move_ && !move_->finished) return DeviceState::busy;
  return DeviceState::ready;
}

std::string ModbusAxis::state_detail() const {
  std::lock_guard lock(state_mutex_);
  return link_failure_.empty() ? detail_ : link_failure_;
}

// --- Axis ------------------------------------------------------------------------------------------------

MoveId ModbusAxis::start_move(double position, double speed, Deadline deadline) {
  check_connection_and_config();
  const char* unit = options_.kind == AxisKind::rotary ? "°" : " mm";
  if (!std::isfinite(position)) throw DeviceError(name(), DeviceErrorKind::refused, "target position is not finite");
  if (!std::isfinite(speed) || speed <= 0.0 || speed > options_.max_speed) {
    throw DeviceError(
        name(), DeviceErrorKind::refused,
        "speed " + std::to_string(speed) + unit + "/s is outside (0, " + std::to_string(options_.max_speed) + "]");
  }
  if ((options_.min_position && position < *options_.min_position) ||
      (options_.max_position && position > *options_.max_position)) {
    throw DeviceError(name(), DeviceErrorKind::refused,
                      "target " + std::to_string(position) + unit + " is outside the configured travel");
  }
  {
    std::lock_guard lock(state_mutex_);
    if (homing_required_) throw DeviceError(name(), DeviceErrorKind::refused, "homing required: " + homing_reason_);
    if (move_ && !move_->finished) throw DeviceError(name(), DeviceErrorKind::refused, "a move is already running");
  }
  const std::int64_t target = pulses_from_position(position);
  if (target < std::numeric_limits<std::int32_t>::min() || target > std::numeric_limits<std::int32_t>::max()) {
    throw DeviceError(name(), DeviceErrorKind::refused, "target is beyond the drive's 32-bit position range");
  }
  stop_abandoned_move(deadline);
  const DriveState drive = read_drive(deadline);
  if (bit(drive.status_bits, options_.profile.fault_bit)) throw_alarm(deadline, "before the move");
  const AxisProfile& profile = options_.profile;
  const double rpm = std::max(motor_rpm_from_speed(speed), 1.0);
  Move move;
  move.stops_at_start = stop_generation_.load();
  move.target_pulses = target;
  move.start_feedback = drive.feedback;
  if (std::llabs(drive.feedback - target) > options_.tolerance_pulses) {
    // Target, velocity and ramps first, then the trigger (modbus-axis.md).
    if (profile.mode.present()) write_value(profile.mode, profile.mode_absolute, "write PR0 mode", deadline);
    write_value(profile.target, target, "write target", deadline);
    const double pulses_per_s = rpm / 60.0 * options_.pulses_per_revolution;
    write_value(profile.velocity,
                profile.velocity_unit == VelocityUnit::motor_rpm ? std::llround(rpm) : std::llround(pulses_per_s),
                "write velocity", deadline);
    auto ramp = [&](int ms_per_1000_rpm) -> std::int64_t {
      if (profile.ramp_unit == RampUnit::ms_per_1000_rpm) return ms_per_1000_rpm;
      return std::llround((1000.0 / 60.0 * options_.pulses_per_revolution) / (ms_per_1000_rpm / 1000.0));
    };
    if (profile.acceleration.present())
      write_value(profile.acceleration, ramp(options_.acceleration_ms_per_1000_rpm), "write acceleration", deadline);
    if (profile.deceleration.present())
      write_value(profile.deceleration, ramp(options_.deceleration_ms_per_1000_rpm), "write deceleration", deadline);
    motion_commanded();
    run_command(profile.start_move, "trigger the move", deadline);
    move.triggered_at_all = true;
    move.triggered = HostClock::now();
    // The ramp time is the drive's; a simulated drive on a scaled world clock takes it in fewer host seconds.
    const double allowed_s =
        kMoveDeadlineFactor * trapezoid_time_s(target - drive.feedback, std::round(rpm)) / bus_->drive_time_scale() +
        kMoveDeadlineSlack_s;
    move.own_deadline =
        move.triggered + std::chrono::duration_cast<HostClock::duration>(std::chrono::duration<double>(allowed_s));
  } else {
    move.finished = true;  // already there: nothing is triggered (modbus-axis.md)
  }
  std::lock_guard lock(state_mutex_);
  move.id = next_move_id_++;
  move_ = move;
  return move.id;
}

AxisMoveResult ModbusAxis::wait_move(MoveId id, Deadline deadline) {
  Move move;
  {
    std::lock_guard lock(state_mutex_);
    if (!move_ || move_->id != id)
      throw std::invalid_argument(name() + ": move " + std::to_string(id) + " is not the latest move");
    move = *move_;
  }
  // A stop since the move was started (also one before this wait began) ends it unreached.
  const std::uint64_t stops_before = move.stops_at_start;
  auto finish = [&](bool reached, std::int64_t feedback) {
    std::lock_guard lock(state_mutex_);
    if (move_ && move_->id == id) move_->finished = true;
    if (reached) settled_at_locked(feedback);  // seen done at its target: a reference for the re-home rule
    return AxisMoveResult{reached, position_from_pulses(feedback)};
  };
  auto fail = [&] {
    const bool stopped = try_quick_stop();
    std::lock_guard lock(state_mutex_);
    if (!stopped) abandoned_move_ = true;
    if (move_ && move_->id == id) move_->finished = true;
  };
  if (!move.triggered_at_all) {
    const DriveState drive = read_drive(deadline);
    return finish(true, drive.feedback);
  }
  const AxisProfile& profile = options_.profile;
  const auto start_deadline = move.triggered + std::chrono::milliseconds(options_.start_timeout_ms);
  for (;;) {
    DriveState drive;
    try {
      drive = read_drive(deadline, true);
    } catch (const DeviceError&) {
      fail();
      throw;
    }
    const auto now = HostClock::now();
    const bool at_target = std::llabs(drive.feedback - move.target_pulses) <= options_.tolerance_pulses;
    if (bit(drive.status_bits, profile.fault_bit)) {
      fail();
      throw_alarm(deadline, "during the move");
    }
    if (profile.homed_bit >= 0 && !bit(drive.status_bits, profile.homed_bit)) {
      // The drive was homed when the move began (start_move refuses otherwise): a power cycle under the move
      // (the link dropped and was reopened on a drive counting from 0 again). Its target means nothing now.
      fail();
      throw DeviceError(name(), DeviceErrorKind::motion_failed,
                        "the drive lost its home during the move (a power cycle?): the move is abandoned; " +
                            std::string("home the axis before the next move"));
    }
    if (stop_generation_.load() != stops_before) return finish(false, drive.feedback);
    // The old "done" is still set right after the trigger: trust it only once the drive has visibly started.
    if (!move.started && (bit(drive.status_bits, profile.running_bit) ||
                          std::llabs(drive.feedback - move.start_feedback) > options_.tolerance_pulses)) {
      move.started = true;
    }
    if (move.started && bit(drive.status_bits, profile.done_bit) && !bit(drive.status_bits, profile.running_bit) &&
        at_target) {
      return finish(true, drive.feedback);
    }
    if (!move.started && now >= start_deadline) {
      if (at_target) return finish(true, drive.feedback);
      fail();
      throw DeviceError(
          name(), DeviceErrorKind::motion_failed,
          "drive did not start within " + std::to_string(options_.start_timeout_ms) + " ms of the trigger");
    }
    if (now >= move.own_deadline) {
      fail();
      throw DeviceError(name(), DeviceErrorKind::motion_failed,
                        "move not done within its deadline (1.5x the ramp time + 1 s): feedback " +
                            std::to_string(drive.feedback) + ", target " + std::to_string(move.target_pulses) +
                            " pulses");
    }
    if (now >= deadline) {
      fail();
      throw DeviceError(name(), DeviceErrorKind::timeout,
                        "move not done by the caller's deadline; the drive was told to stop");
    }
    std::this_thread::sleep_for(
        std::min<HostClock::duration>(std::chrono::milliseconds(options_.poll_interval_ms), deadline - now));
  }
}

void ModbusAxis::stop(Deadline deadline) {
  {
    std::lock_guard lock(state_mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, "not connected");
  }
  ++stop_generation_;
  motion_commanded();
  run_command(options_.profile.quick_stop, "quick stop", deadline);
}

void ModbusAxis::home(Deadline deadline) {
  {
    std::lock_guard lock(state_mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, "not connected");
  }
  if (options_.profile.home.empty())
    throw DeviceError(name(), DeviceErrorKind::refused, "the profile has no homing command");
  stop_abandoned_move(deadline);
  const DriveState before = read_drive(deadline);
  if (bit(before.status_bits, options_.profile.fault_bit)) throw_alarm(deadline, "before homing");
  motion_commanded();
  run_command(options_.profile.home, "start homing", deadline);
  const auto triggered = HostClock::now();
  bool started = false;
  for (;;) {
    DriveState drive;
    try {
      drive = read_drive(deadline, true);
    } catch (const DeviceError&) {
      try_quick_stop();
      throw;
    }
    if (bit(drive.status_bits, options_.profile.fault_bit)) {
      try_quick_stop();
      throw_alarm(deadline, "during homing");
    }
    const bool running = bit(drive.status_bits, options_.profile.running_bit);
    started = started || running || drive.feedback != before.feedback;
    const bool settled =
        (started || HostClock::now() - triggered >= std::chrono::milliseconds(options_.start_timeout_ms)) && !running;
    if (settled && bit(drive.status_bits, options_.profile.done_bit) &&
        (options_.profile.homed_bit < 0 || bit(drive.status_bits, options_.profile.homed_bit))) {
      std::lock_guard lock(state_mutex_);
      homing_required_ = false;
      homing_reason_.clear();
      alarm_seen_ = false;
      settled_at_locked(drive.feedback);
      detail_ = "homed";
      return;
    }
    if (HostClock::now() >= deadline) {
      try_quick_stop();
      throw DeviceError(name(), DeviceErrorKind::timeout,
                        "homing not finished by the deadline; the drive was told to stop");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(options_.poll_interval_ms));
  }
}

void ModbusAxis::set_zero(Deadline deadline) {
  check_connection_and_config();
  if (options_.profile.set_zero.empty())
    throw DeviceError(name(), DeviceErrorKind::refused, "the profile has no set-zero command");
  motion_commanded();
  run_command(options_.profile.set_zero, "set zero", deadline);
  // Confirm it took: the feedback reads 0 within tolerance.
  for (;;) {
    const DriveState drive = read_drive(deadline, true);
    if (std::llabs(drive.feedback) <= options_.tolerance_pulses) {
      std::lock_guard lock(state_mutex_);
      settled_at_locked(drive.feedback);
      return;
    }
    if (HostClock::now() >= deadline) {
      throw DeviceError(name(), DeviceErrorKind::motion_failed,
                        "set zero sent but the feedback still reads " + std::to_string(drive.feedback));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(options_.poll_interval_ms));
  }
}

void ModbusAxis::clear_alarm(Deadline deadline) {
  {
    std::lock_guard lock(state_mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, "not connected");
  }
  run_command(options_.profile.clear_alarm, "clear alarm", deadline);
  {
    // Clearing says there was an alarm, seen by a poll or not (the re-home rule, (c)).
    std::lock_guard lock(state_mutex_);
    alarm_seen_ = true;
  }
  // Read the status again: an alarm clear may lose the home (modbus-axis.md).
  const DriveState drive = read_drive(deadline);
  std::lock_guard lock(state_mutex_);
  alarm_active_ = bit(drive.status_bits, options_.profile.fault_bit);
  if (alarm_active_) {
    detail_ = "drive alarm still set after clearing";
    return;
  }
  if (homing_required_) {
    detail_ = "alarm cleared; homing required: " + homing_reason_;
  } else {
    detail_ = "alarm cleared";
  }
}

AxisStatus ModbusAxis::status(Deadline deadline) {
  {
    std::lock_guard lock(state_mutex_);
    if (!connected_) throw DeviceError(name(), DeviceErrorKind::not_connected, "not connected");
  }
  stop_abandoned_move(deadline);
  const DriveState drive = read_drive(deadline);
  const AxisProfile& profile = options_.profile;
  AxisStatus result;
  result.fault = bit(drive.status_bits, profile.fault_bit);
  result.enabled = bit(drive.status_bits, profile.enabled_bit);
  result.running = bit(drive.status_bits, profile.running_bit);
  result.done = bit(drive.status_bits, profile.done_bit);
  result.homed = bit(drive.status_bits, profile.homed_bit);
  {
    std::lock_guard lock(state_mutex_);
    result.homing_required = homing_required_;
    result.homing_reason = homing_reason_;
  }
  result.position = position_from_pulses(drive.feedback);
  if (result.fault && profile.alarm.present()) {
    result.alarm_code = static_cast<int>(read_value(profile.alarm, "read alarm", deadline));
    result.alarm_text = alarm_text(result.alarm_code);
  }
  return result;
}

}  // namespace scancell::drivers::modbus
