#include "drivers/modbus/axis_profile.h"

#include <stdexcept>

#include <nlohmann/json.hpp>

namespace scancell::drivers::modbus {
namespace {

using Json = nlohmann::json;

Json field_to_json(const RegisterField& field) { return {{"address", field.address}, {"words", field.words}}; }

RegisterField field_from_json(const Json& object, const char* key, RegisterField field) {
  auto it = object.find(key);
  if (it == object.end()) return field;
  if (it->is_null()) return RegisterField{};
  if (!it->is_object()) throw std::invalid_argument(std::string("profile.") + key + " must be {address, words}");
  field.address = it->value("address", field.address);
  field.words = it->value("words", field.words);
  return field;
}

Json writes_to_json(const std::vector<RegisterWrite>& writes) {
  Json array = Json::array();
  for (const auto& write : writes) {
    array.push_back({{"address", write.field.address}, {"words", write.field.words}, {"value", write.value}});
  }
  return array;
}

std::vector<RegisterWrite> writes_from_json(const Json& object, const char* key, std::vector<RegisterWrite> writes) {
  auto it = object.find(key);
  if (it == object.end()) return writes;
  if (!it->is_array()) throw std::invalid_argument(std::string("profile.") + key + " must be an array of writes");
  writes.clear();
  for (const Json& item : *it) {
    if (!item.is_object() || !item.contains("address") || !item.contains("value")) {
      throw std::invalid_argument(std::string("profile.") + key + ": each write needs address and value");
    }
    writes.push_back({{item.at("address").get<int>(), item.value("words", 1)}, item.at("value").get<std::int64_t>()});
  }
  return writes;
}

void check_field(const RegisterField& field, const char* name, bool required) {
  if (!field.present()) {
    if (required) throw std::invalid_argument(std::string("profile: '") + name + "' register is required");
    return;
  }
  if (field.address > 0xFFFF || (field.words != 1 && field.words != 2) || field.address + field.words - 1 > 0xFFFF) {
    throw std::invalid_argument(std::string("profile: '") + name + "' must be an address 0..65535 of 1 or 2 words");
  }
}

}  // namespace

void AxisProfile::Check() const {
  if (unit_id < 1 || unit_id > 247) throw std::invalid_argument("profile: unit_id must be 1..247");
  check_field(pulses_per_revolution, "pulses_per_revolution", false);
  check_field(mode, "mode", false);
  check_field(target, "target", true);
  check_field(velocity, "velocity", true);
  check_field(acceleration, "acceleration", false);
  check_field(deceleration, "deceleration", false);
  check_field(feedback, "feedback", true);
  check_field(status, "status", true);
  check_field(alarm, "alarm", false);
  if (target.words != 2 || feedback.words != 2) {
    throw std::invalid_argument("profile: target and feedback must be 32-bit (2 words)");
  }
  for (const auto* commands : {&start_move, &home, &set_zero, &quick_stop, &clear_alarm}) {
    for (const auto& write : *commands) check_field(write.field, "command write", true);
  }
  if (start_move.empty() || quick_stop.empty())
    throw std::invalid_argument("profile: start_move and quick_stop are required");
  for (int bit : {fault_bit, enabled_bit, running_bit, done_bit, homed_bit}) {
    if (bit < -1 || bit >= 16 * status.words)
      throw std::invalid_argument("profile: a status bit is outside the status register");
  }
  if (done_bit < 0) throw std::invalid_argument("profile: done_bit is required (moves wait for it)");
}

AxisProfile leadshine_profile() {
  AxisProfile profile;
  profile.name = "leadshine";
  profile.alarms = {{0x01, "over-current"},     {0x02, "over-voltage"},  {0x03, "under-voltage"},
                    {0x04, "over-temperature"}, {0x05, "encoder fault"}, {0x06, "position error too large"},
                    {0x07, "motor phase loss"}, {0x08, "EEPROM error"}};
  return profile;
}

AxisProfile oriental_az_profile() {
  AxisProfile profile;
  profile.name = "oriental_az";
  profile.pulses_per_revolution = {};  // the AZ works in steps of its own resolution setting: not read here
  profile.mode = {0x005A, 2};
  profile.mode_absolute = 1;
  profile.target = {0x005C, 2};
  profile.velocity = {0x005E, 2};
  profile.velocity_unit = VelocityUnit::pulses_per_s;
  profile.acceleration = {0x0060, 2};
  profile.deceleration = {0x0062, 2};
  profile.ramp_unit = RampUnit::pulses_per_s2;
  profile.feedback = {0x00CC, 2};
  profile.status = {0x007F, 1};                                         // driver output status, lower word (unverified)
  profile.alarm = {0x0080, 2};                                          // present alarm (unverified)
  profile.start_move = {{{0x0066, 2}, 1}};                              // direct-data trigger
  profile.home = {{{0x007D, 1}, 0x0010}, {{0x007D, 1}, 0x0000}};        // HOME input on, then off (unverified)
  profile.set_zero = {{{0x018A, 2}, 1}};                                // P-PRESET maintenance command (unverified)
  profile.quick_stop = {{{0x007D, 1}, 0x0020}, {{0x007D, 1}, 0x0000}};  // STOP input pulse (unverified)
  profile.clear_alarm = {{{0x0180, 2}, 1}};                             // alarm reset (unverified)
  profile.fault_bit = 7;                                                // ALM-A
  profile.enabled_bit = 5;                                              // READY
  profile.running_bit = 13;                                             // MOVE
  profile.done_bit = 14;                                                // IN-POS
  profile.homed_bit = 4;                                                // HOME-END
  profile.alarms = {{0x10, "excessive position deviation"},
                    {0x20, "overcurrent"},
                    {0x21, "main circuit overheat"},
                    {0x22, "overvoltage"},
                    {0x25, "undervoltage"},
                    {0x30, "overload"},
                    {0x42, "sensor error"}};
  return profile;
}

AxisProfile builtin_profile(const std::string& name) {
  if (name == "leadshine") return leadshine_profile();
  if (name == "oriental_az") return oriental_az_profile();
  throw std::invalid_argument("profile \"" + name + "\" is not built in (leadshine, oriental_az, or an object)");
}

Json profile_to_json(const AxisProfile& p) {
  Json alarms = Json::object();
  for (const auto& [code, text] : p.alarms) alarms[std::to_string(code)] = text;
  return {{"name", p.name},
          {"unit_id", p.unit_id},
          {"word_order", p.word_order == WordOrder::high_first ? "high_first" : "low_first"},
          {"pulses_per_revolution", field_to_json(p.pulses_per_revolution)},
          {"mode", field_to_json(p.mode)},
          {"mode_absolute", p.mode_absolute},
          {"target", field_to_json(p.target)},
          {"velocity", field_to_json(p.velocity)},
          {"velocity_unit", p.velocity_unit == VelocityUnit::motor_rpm ? "motor_rpm" : "pulses_per_s"},
          {"acceleration", field_to_json(p.acceleration)},
          {"deceleration", field_to_json(p.deceleration)},
          {"ramp_unit", p.ramp_unit == RampUnit::ms_per_1000_rpm ? "ms_per_1000_rpm" : "pulses_per_s2"},
          {"feedback", field_to_json(p.feedback)},
          {"status", field_to_json(p.status)},
          {"alarm", field_to_json(p.alarm)},
          {"start_move", writes_to_json(p.start_move)},
          {"home", writes_to_json(p.home)},
          {"set_zero", writes_to_json(p.set_zero)},
          {"quick_stop", writes_to_json(p.quick_stop)},
          {"clear_alarm", writes_to_json(p.clear_alarm)},
          {"fault_bit", p.fault_bit},
          {"enabled_bit", p.enabled_bit},
          {"running_bit", p.running_bit},
          {"done_bit", p.done_bit},
          {"homed_bit", p.homed_bit},
          {"alarms", alarms}};
}

AxisProfile profile_from_json(const Json& object, const AxisProfile& base) {
  if (!object.is_object()) throw std::invalid_argument("profile must be a JSON object");
  AxisProfile p = base;
  try {
    p.name = object.value("name", p.name.empty() ? std::string("custom") : p.name);
    p.unit_id = object.value("unit_id", p.unit_id);
    if (object.contains("word_order")) {
      const std::string order = object.at("word_order").get<std::string>();
      if (order != "high_first" && order != "low_first")
        throw std::invalid_argument("profile.word_order must be high_first or low_first");
      p.word_order = order == "high_first" ? WordOrder::high_first : WordOrder::low_first;
    }
    p.pulses_per_revolution = field_from_json(object, "pulses_per_revolution", p.pulses_per_revolution);
    p.mode = field_from_json(object, "mode", p.mode);
    p.mode_absolute = object.value("mode_absolute", p.mode_absolute);
    p.target = field_from_json(object, "target", p.target);
    p.velocity = field_from_json(object, "velocity", p.velocity);
    if (object.contains("velocity_unit")) {
      const std::string unit = object.at("velocity_unit").get<std::string>();
      if (unit != "motor_rpm" && unit != "pulses_per_s")
        throw std::invalid_argument("profile.velocity_unit must be motor_rpm or pulses_per_s");
      p.velocity_unit = unit == "motor_rpm" ? VelocityUnit::motor_rpm : VelocityUnit::pulses_per_s;
    }
    p.acceleration = field_from_json(object, "acceleration", p.acceleration);
    p.deceleration = field_from_json(object, "deceleration", p.deceleration);
    if (object.contains("ramp_unit")) {
      const std::string unit = object.at("ramp_unit").get<std::string>();
      if (unit != "ms_per_1000_rpm" && unit != "pulses_per_s2")
        throw std::invalid_argument("profile.ramp_unit must be ms_per_1000_rpm or pulses_per_s2");
      p.ramp_unit = unit == "ms_per_1000_rpm" ? RampUnit::ms_per_1000_rpm : RampUnit::pulses_per_s2;
    }
    p.feedback = field_from_json(object, "feedback", p.feedback);
    p.status = field_from_json(object, "status", p.status);
    p.alarm = field_from_json(object, "alarm", p.alarm);
    p.start_move = writes_from_json(object, "start_move", p.start_move);
    p.home = writes_from_json(object, "home", p.home);
    p.set_zero = writes_from_json(object, "set_zero", p.set_zero);
    p.quick_stop = writes_from_json(object, "quick_stop", p.quick_stop);
    p.clear_alarm = writes_from_json(object, "clear_alarm", p.clear_alarm);
    p.fault_bit = object.value("fault_bit", p.fault_bit);
    p.enabled_bit = object.value("enabled_bit", p.enabled_bit);
    p.running_bit = object.value("running_bit", p.running_bit);
    p.done_bit = object.value("done_bit", p.done_bit);
    p.homed_bit = object.value("homed_bit", p.homed_bit);
    if (object.contains("alarms")) {
      p.alarms.clear();
      for (const auto& [code, text] : object.at("alarms").items())
        p.alarms[std::stoi(code, nullptr, 0)] = text.get<std::string>();
    }
  } catch (const Json::exception& error) {
    throw std::invalid_argument(std::string("profile: ") + error.what());
  }
  p.Check();
  return p;
}

std::uint32_t join_words(std::uint16_t first, std::uint16_t second, WordOrder order) {
  const std::uint32_t high = order == WordOrder::high_first ? first : second;
  const std::uint32_t low = order == WordOrder::high_first ? second : first;
  return (high << 16) | low;
}

void split_words(std::uint32_t value, WordOrder order, std::uint16_t& first, std::uint16_t& second) {
  const auto high = static_cast<std::uint16_t>(value >> 16);
  const auto low = static_cast<std::uint16_t>(value & 0xFFFFu);
  first = order == WordOrder::high_first ? high : low;
  second = order == WordOrder::high_first ? low : high;
}

std::int32_t to_signed(std::uint32_t value) { return static_cast<std::int32_t>(value); }

}  // namespace scancell::drivers::modbus
