#include "base/settings_reader.h"

#include <cmath>
#include <limits>
#include <sstream>

namespace scancell::base {
namespace {

using Json = nlohmann::json;

constexpr std::size_t kShownCharacters = 60;

std::string number_text(double value) {
  std::ostringstream text;
  text << value;
  return text.str();
}

std::string with_unit(const char* unit) { return unit && *unit ? std::string(" ") + unit : std::string(); }

}  // namespace

SettingsError::SettingsError(const std::string& where, const std::string& what)
    : std::invalid_argument(where.empty() ? what : where + ": " + what), where_(where), detail_(what) {}

SettingsError SettingsError::nested_in(const std::string& outer) const {
  return SettingsError(json_path(outer, where_), detail_);
}

std::string json_path(const std::string& where, std::string_view key) {
  std::string path = where;
  if (!path.empty() && !key.empty()) path.append(".");
  return path.append(key);
}

std::string json_path(const std::string& where, std::size_t index) {
  std::string path = where;
  return path.append("[").append(std::to_string(index)).append("]");
}

std::string shown(const Json& value) {
  if ((value.is_array() || value.is_object()) && value.size() > 8) {
    return std::string(value.is_array() ? "a list" : "an object") + " of " + std::to_string(value.size()) + " items";
  }
  std::string text = value.dump();
  if (text.size() > kShownCharacters) text = text.substr(0, kShownCharacters) + "…";
  return text;
}

std::string range_text(NumberRange range, const char* unit) {
  return number_text(range.min) + " … " + number_text(range.max) + with_unit(unit);
}

std::string range_text(IntegerRange range) {
  return "an integer in " + std::to_string(range.min) + " … " + std::to_string(range.max);
}

std::string range_text(CountRange range) { return std::to_string(range.min) + " … " + std::to_string(range.max); }

double read_number(const Json& value, const std::string& where, NumberRange range, const char* unit) {
  const double number = value.is_number() ? value.get<double>() : std::nan("");
  if (!value.is_number() || !std::isfinite(number) || number < range.min || number > range.max) {
    throw SettingsError(where, "is " + shown(value) + "; it must be a number in " + range_text(range, unit));
  }
  return number;
}

std::int64_t read_integer(const Json& value, const std::string& where, IntegerRange range) {
  bool ok = value.is_number_integer();
  std::int64_t number = 0;
  if (ok && value.is_number_unsigned()) {
    const auto unsigned_number = value.get<std::uint64_t>();
    ok = unsigned_number <= static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
    number = static_cast<std::int64_t>(unsigned_number);
  } else if (ok) {
    number = value.get<std::int64_t>();
  }
  if (!ok || number < range.min || number > range.max) {
    throw SettingsError(where, "is " + shown(value) + "; it must be " + range_text(range));
  }
  return number;
}

std::string read_text(const Json& value, const std::string& where) {
  if (!value.is_string()) throw SettingsError(where, "is " + shown(value) + "; it must be a string");
  return value.get<std::string>();
}

std::array<double, 3> read_vector3(const Json& value, const std::string& where, const char* unit) {
  const auto finite = [](const Json& item) { return item.is_number() && std::isfinite(item.get<double>()); };
  if (!value.is_array() || value.size() != 3 || !finite(value[0]) || !finite(value[1]) || !finite(value[2])) {
    throw SettingsError(where,
                        "is " + shown(value) + "; it must be [x, y, z] (3 finite numbers" + with_unit(unit) + ")");
  }
  return {value[0].get<double>(), value[1].get<double>(), value[2].get<double>()};
}

SettingsReader::SettingsReader(const Json& object, std::string where) : object_(&object), where_(std::move(where)) {
  if (!object.is_object()) throw SettingsError(where_, "is " + shown(object) + "; it must be a JSON object");
}

std::string SettingsReader::where(std::string_view key) const { return json_path(where_, key); }

void SettingsReader::fail(std::string_view key, const std::string& what) const {
  throw SettingsError(where(key), what);
}

bool SettingsReader::has(const char* key) const { return object_->contains(key); }

const Json* SettingsReader::find(const char* key) {
  known_.insert(key);
  const auto it = object_->find(key);
  return it == object_->end() ? nullptr : &*it;
}

const Json* SettingsReader::raw(const char* key) { return find(key); }

const Json& SettingsReader::required(const char* key) {
  const Json* value = find(key);
  if (!value) fail(key, "is missing");
  return *value;
}

void SettingsReader::text(const char* key, std::string& value) {
  if (const Json* item = find(key)) value = read_text(*item, where(key));
}

void SettingsReader::choice(const char* key, std::string& value, std::initializer_list<std::string_view> choices) {
  std::string chosen = value;
  text(key, chosen);
  for (const std::string_view option : choices) {
    if (option == chosen) {
      value = chosen;
      return;
    }
  }
  std::string list;
  for (const std::string_view option : choices) list.append(list.empty() ? "\"" : ", \"").append(option).append("\"");
  fail(key, "is \"" + chosen + "\"; it must be one of " + list);
}

void SettingsReader::flag(const char* key, bool& value) {
  if (const Json* item = find(key)) {
    if (!item->is_boolean()) fail(key, "is " + shown(*item) + "; it must be true or false");
    value = item->get<bool>();
  }
}

void SettingsReader::integer(const char* key, int& value, long long minimum, long long maximum) {
  if (const Json* item = find(key)) value = static_cast<int>(read_integer(*item, where(key), {minimum, maximum}));
}

void SettingsReader::integer(const char* key, std::int64_t& value, IntegerRange range) {
  if (const Json* item = find(key)) value = read_integer(*item, where(key), range);
}

void SettingsReader::unsigned_integer(const char* key, std::uint64_t& value, std::uint64_t minimum,
                                      std::uint64_t maximum) {
  if (const Json* item = find(key)) {
    const bool ok = item->is_number_unsigned() || (item->is_number_integer() && item->get<std::int64_t>() >= 0);
    const std::uint64_t number = ok ? item->get<std::uint64_t>() : 0;
    if (!ok || number < minimum || number > maximum) {
      fail(key, "is " + shown(*item) + "; it must be an integer in " + std::to_string(minimum) + " … " +
                    std::to_string(maximum));
    }
    value = number;
  }
}

void SettingsReader::port(const char* key, std::uint16_t& value) {
  int wide = value;
  integer(key, wide, 1, 65535);
  value = static_cast<std::uint16_t>(wide);
}

void SettingsReader::number(const char* key, double& value, NumberRange range, const char* unit) {
  if (const Json* item = find(key)) value = read_number(*item, where(key), range, unit);
}

void SettingsReader::vector3(const char* key, std::array<double, 3>& value, const char* unit) {
  if (const Json* item = find(key)) value = read_vector3(*item, where(key), unit);
}

void SettingsReader::vector3(const char* key, std::optional<std::array<double, 3>>& value, const char* unit) {
  if (const Json* item = find(key)) value = read_vector3(*item, where(key), unit);
}

void SettingsReader::numbers(const char* key, std::vector<double>& value, CountRange count, NumberRange range,
                             const char* unit) {
  const Json* item = find(key);
  if (!item) return;
  if (!item->is_array() || item->size() < count.min || item->size() > count.max) {
    fail(key, "is " + shown(*item) + "; it must be a list of " + range_text(count) + " numbers, each in " +
                  range_text(range, unit));
  }
  std::vector<double> numbers;
  numbers.reserve(item->size());
  for (std::size_t i = 0; i < item->size(); ++i) {
    numbers.push_back(read_number((*item)[i], json_path(where(key), i), range, unit));
  }
  value = std::move(numbers);
}

std::optional<SettingsReader> SettingsReader::object(const char* key) {
  const Json* item = find(key);
  if (!item) return std::nullopt;
  return SettingsReader(*item, where(key));
}

void SettingsReader::allow_only(std::initializer_list<std::string_view> allowed) const {
  std::set<std::string> keys;
  for (const std::string_view key : allowed) keys.emplace(key);
  allow_only(keys);
}

void SettingsReader::allow_only(const std::set<std::string>& allowed) const { refuse_keys_outside(allowed); }

void SettingsReader::refuse_unknown() const {
  refuse_keys_outside(std::set<std::string>(known_.begin(), known_.end()));
}

// One unknown key is named as the path ("job.stage_position_mm: unknown key (allowed: …)"), several in
// the object's path; the allowed keys are listed, since the fix is nearly always a spelling.
void SettingsReader::refuse_keys_outside(const std::set<std::string>& allowed) const {
  std::vector<std::string> unknown;
  for (const auto& [key, item] : object_->items()) {
    if (!allowed.count(key)) unknown.push_back(key);
  }
  if (unknown.empty()) return;
  std::string allowed_list;
  for (const std::string& key : allowed) allowed_list.append(allowed_list.empty() ? "" : ", ").append(key);
  const std::string hint = " (allowed: " + (allowed_list.empty() ? std::string("none") : allowed_list) + ")";
  if (unknown.size() == 1) throw SettingsError(where(unknown.front()), "unknown key" + hint);
  std::string list;
  for (const std::string& key : unknown) list.append(list.empty() ? "'" : ", '").append(key).append("'");
  throw SettingsError(where_, "unknown keys " + list + hint);
}

std::vector<std::string> SettingsReader::unknown_keys() const {
  std::vector<std::string> unknown;
  for (const auto& [key, item] : object_->items()) {
    if (!known_.count(key)) unknown.push_back(where(key));
  }
  return unknown;
}

}  // namespace scancell::base
