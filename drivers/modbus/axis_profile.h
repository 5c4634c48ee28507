#pragma once
// Register-map profiles of Modbus stepper drives (modbus-axis.md) as data: a struct table the driver and
// the simulator both read, and its JSON form, so a user can describe a drive the code has never seen in
// config (`devices.turntable.profile` = "leadshine" | "oriental_az" | { … }). No libmodbus here.

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

namespace scancell::drivers::modbus {

enum class WordOrder {
  high_first,  // the 32-bit value's high word at the lower address (Leadshine, Oriental)
  low_first,
};

// One value in the map: its first register and its width (1 register = 16 bit, 2 = 32 bit).
struct RegisterField {
  int address = -1;  // -1: the drive has no such register
  int words = 1;
  bool present() const { return address >= 0; }
};

// One register write of a command (a value written to one register; 32-bit fields with one FC16).
struct RegisterWrite {
  RegisterField field;
  std::int64_t value = 0;
};

enum class VelocityUnit {
  motor_rpm,     // Leadshine: motor revolutions per minute
  pulses_per_s,  // Oriental AZ: Hz
};
enum class RampUnit {
  ms_per_1000_rpm,  // Leadshine: the time to change speed by 1000 rpm
  pulses_per_s2,    // Oriental AZ: Hz/s
};

struct AxisProfile {
  std::string name;
  int unit_id = 1;
  WordOrder word_order = WordOrder::high_first;

  RegisterField pulses_per_revolution{0x0000, 2};  // read at connect, checked against config
  RegisterField mode{0x6200, 1};                   // written before each move
  std::int64_t mode_absolute = 0x01;
  RegisterField target{0x6201, 2};  // signed pulses
  RegisterField velocity{0x6203, 1};
  VelocityUnit velocity_unit = VelocityUnit::motor_rpm;
  RegisterField acceleration{0x6204, 1};
  RegisterField deceleration{0x6205, 1};
  RampUnit ramp_unit = RampUnit::ms_per_1000_rpm;
  RegisterField feedback{0x1014, 2};  // signed pulses
  RegisterField status{0x1003, 1};
  RegisterField alarm{0x2203, 1};

  // Commands: each a sequence of writes (a value to a command register, or a pulse set then released).
  std::vector<RegisterWrite> start_move{{{0x6002, 1}, 0x10}};  // run PR0
  std::vector<RegisterWrite> home{{{0x6002, 1}, 0x20}};
  std::vector<RegisterWrite> set_zero{{{0x6002, 1}, 0x21}};
  std::vector<RegisterWrite> quick_stop{{{0x6002, 1}, 0x40}};
  std::vector<RegisterWrite> clear_alarm{{{0x1801, 1}, 0x1111}};

  // Status bits (bit numbers in the status field); -1 = not reported.
  int fault_bit = 0;
  int enabled_bit = 1;
  int running_bit = 2;
  int done_bit = 4;
  int homed_bit = 5;

  // Alarm codes and what they mean.
  std::map<int, std::string> alarms;

  // Throws std::invalid_argument naming the field that is inconsistent.
  void Check() const;
};

// modbus-axis.md's default: Leadshine-style "PR0 immediate trigger" (iEM-RS/CS2RS, CL57RS/iDM-RS).
AxisProfile leadshine_profile();
// Oriental Motor AZ "direct data operation". The addresses of the operation registers are those of
// modbus-axis.md; the status, alarm and command registers are from the AZ manual's register list as
// understood here and are NOT verified against a drive: check them before use.
AxisProfile oriental_az_profile();

// "leadshine" or "oriental_az"; throws std::invalid_argument for another name.
AxisProfile builtin_profile(const std::string& name);

// JSON form: {"name": …, "unit_id": 1, "word_order": "high_first", "pulses_per_revolution": {"address":
// 0, "words": 2}, …, "start_move": [{"address": 24578, "words": 1, "value": 16}], "alarms": {"1": "…"}}.
// from_json starts from `base` (default: the Leadshine profile) and overrides what the object has.
nlohmann::json profile_to_json(const AxisProfile& profile);
AxisProfile profile_from_json(const nlohmann::json& object, const AxisProfile& base = leadshine_profile());

// 32-bit values in a profile's word order. libmodbus' MODBUS_GET_INT32_FROM_INT16 shifts a signed int,
// which is undefined for a high word ≥ 0x8000: these do it in unsigned arithmetic.
std::uint32_t join_words(std::uint16_t first, std::uint16_t second, WordOrder order);
void split_words(std::uint32_t value, WordOrder order, std::uint16_t& first, std::uint16_t& second);
std::int32_t to_signed(std::uint32_t value);

}  // namespace scancell::drivers::modbus
