#pragma once
// One reader for every settings object that comes from outside: the daemon's config file, the cell setup,
// the safety limits, a device's section, a job request, a method's params, a simulated scene. Each key is
// read with its type and range checked, keys nobody asked for are refused (a typo must not silently leave
// a default in force) or listed for a warning, and every refusal has one shape, "where: what":
//   cell.stripe.min_width_px: is -1; it must be a number in 0.5 … 100 px
//   devices.robot.hots: unknown key (allowed: command_port, host, …)
// `where` is the JSON path of the key (dots for members, [i] for elements); a request's own fields have
// no prefix. The limits of the hostile-input issue live in the callers' range tables (jobs/job_limits.h,
// base/bounded_json.h); this file only applies them.

#include <array>
#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace scancell::base {

// A closed range of a number, of an integer, or of a list's length.
struct NumberRange {
  double min;
  double max;
};
struct IntegerRange {
  std::int64_t min;
  std::int64_t max;
};
struct CountRange {
  std::size_t min;
  std::size_t max;
};

// A refused setting: what() is "where: what".
class SettingsError : public std::invalid_argument {
 public:
  SettingsError(const std::string& where, const std::string& what);
  const std::string& where() const { return where_; }
  const std::string& detail() const { return detail_; }  // the "what" part
  // The same refusal for a reader that was handed an inner object: `outer` goes in front of the path.
  SettingsError nested_in(const std::string& outer) const;

 private:
  std::string where_;
  std::string detail_;
};

// "a.b" from ("a", "b"), "b" from ("", "b"); "a[3]" from ("a", 3).
std::string json_path(const std::string& where, std::string_view key);
std::string json_path(const std::string& where, std::size_t index);

// How a value is shown in a refusal: short (a long string or a big array is cut).
std::string shown(const nlohmann::json& value);
std::string range_text(NumberRange range, const char* unit = "");
std::string range_text(IntegerRange range);
std::string range_text(CountRange range);

// One value already picked out, named `where` in the refusal. A JSON number always converts to a double
// (an integer beyond 2^53 to the nearest one): then finite and in range, which also refuses 1e308, NaN and
// infinities. An integer must be a JSON integer that fits the range (nlohmann keeps 1e308 and 2^64 as
// floats, 2^63 … 2^64−1 as unsigned).
double read_number(const nlohmann::json& value, const std::string& where, NumberRange range, const char* unit = "");
std::int64_t read_integer(const nlohmann::json& value, const std::string& where, IntegerRange range);
std::string read_text(const nlohmann::json& value, const std::string& where);
std::array<double, 3> read_vector3(const nlohmann::json& value, const std::string& where, const char* unit = "mm");

class SettingsReader {
 public:
  // Throws SettingsError unless `object` is a JSON object.
  explicit SettingsReader(const nlohmann::json& object, std::string where = {});

  // The path of a key of this object, for a caller's own refusal; fail() throws with it.
  std::string where(std::string_view key = {}) const;
  [[noreturn]] void fail(std::string_view key, const std::string& what) const;

  bool has(const char* key) const;
  // The raw value of a key (nullptr when absent), marked as known: for values a caller reads itself.
  const nlohmann::json* raw(const char* key);
  // The value of a key that must be there.
  const nlohmann::json& required(const char* key);

  // Each leaves `value` alone when the key is absent and throws SettingsError on a wrong type or range.
  void text(const char* key, std::string& value);
  void choice(const char* key, std::string& value, std::initializer_list<std::string_view> choices);
  void flag(const char* key, bool& value);
  void integer(const char* key, int& value, long long minimum, long long maximum);
  void integer(const char* key, std::int64_t& value, IntegerRange range);
  void unsigned_integer(const char* key, std::uint64_t& value, std::uint64_t minimum, std::uint64_t maximum);
  template <typename Unsigned>
  void unsigned_integer(const char* key, Unsigned& value, std::uint64_t minimum, std::uint64_t maximum) {
    std::uint64_t wide = value;
    unsigned_integer(key, wide, minimum, maximum);
    value = static_cast<Unsigned>(wide);
  }
  void port(const char* key, std::uint16_t& value);
  void number(const char* key, double& value, NumberRange range, const char* unit = "");
  void number(const char* key, double& value, double minimum, double maximum) {
    number(key, value, {minimum, maximum});
  }
  void vector3(const char* key, std::array<double, 3>& value, const char* unit = "mm");
  void vector3(const char* key, std::optional<std::array<double, 3>>& value, const char* unit = "mm");
  // A list of numbers, each in `range`, of a length in `count`.
  void numbers(const char* key, std::vector<double>& value, CountRange count, NumberRange range, const char* unit = "");

  // A member object, read by its own reader (nullopt when absent; a refusal when not an object).
  std::optional<SettingsReader> object(const char* key);

  // Refuses every key not in `allowed` at once (for readers that read their keys lazily).
  void allow_only(std::initializer_list<std::string_view> allowed) const;
  void allow_only(const std::set<std::string>& allowed) const;
  // Throws SettingsError listing the keys no reader asked for.
  void refuse_unknown() const;
  // The paths of the keys no reader asked for (for a warning where unknown keys are tolerated).
  std::vector<std::string> unknown_keys() const;

 private:
  const nlohmann::json* find(const char* key);
  void refuse_keys_outside(const std::set<std::string>& allowed) const;
  const nlohmann::json* object_;
  std::string where_;
  std::set<std::string, std::less<>> known_;
};

}  // namespace scancell::base
