#include "drivers/settings_reader.h"

#include <cmath>
#include <stdexcept>

namespace scancell::drivers {

SettingsReader::SettingsReader(const nlohmann::json& settings) : settings_(settings) {
  if (!settings_.is_object()) throw std::invalid_argument("settings must be a JSON object");
}

const nlohmann::json* SettingsReader::find(const char* key) {
  known_.insert(key);
  auto it = settings_.find(key);
  return it == settings_.end() ? nullptr : &*it;
}

const nlohmann::json* SettingsReader::raw(const char* key) { return find(key); }

void SettingsReader::text(const char* key, std::string& value) {
  if (const auto* item = find(key)) {
    if (!item->is_string()) throw std::invalid_argument(std::string("'") + key + "' must be a string");
    value = item->get<std::string>();
  }
}

void SettingsReader::flag(const char* key, bool& value) {
  if (const auto* item = find(key)) {
    if (!item->is_boolean()) throw std::invalid_argument(std::string("'") + key + "' must be true or false");
    value = item->get<bool>();
  }
}

void SettingsReader::integer(const char* key, int& value, long long minimum, long long maximum) {
  if (const auto* item = find(key)) {
    if (!item->is_number_integer()) throw std::invalid_argument(std::string("'") + key + "' must be an integer");
    const long long v = item->get<long long>();
    if (v < minimum || v > maximum) {
      throw std::invalid_argument(std::string("'") + key + "' = " + std::to_string(v) + " is outside " +
                                  std::to_string(minimum) + ".." + std::to_string(maximum));
    }
    value = static_cast<int>(v);
  }
}

void SettingsReader::port(const char* key, std::uint16_t& value) {
  int v = value;
  integer(key, v, 1, 65535);
  value = static_cast<std::uint16_t>(v);
}

void SettingsReader::number(const char* key, double& value, double minimum, double maximum) {
  if (const auto* item = find(key)) {
    if (!item->is_number()) throw std::invalid_argument(std::string("'") + key + "' must be a number");
    const double v = item->get<double>();
    if (!std::isfinite(v) || v < minimum || v > maximum) {
      throw std::invalid_argument(std::string("'") + key + "' = " + std::to_string(v) + " is outside " +
                                  std::to_string(minimum) + ".." + std::to_string(maximum));
    }
    value = v;
  }
}

void SettingsReader::vector3(const char* key, std::optional<std::array<double, 3>>& value) {
  if (const auto* item = find(key)) {
    if (!item->is_array() || item->size() != 3) {
      throw std::invalid_argument(std::string("'") + key + "' must be an array of 3 numbers");
    }
    std::array<double, 3> v{};
    for (int i = 0; i < 3; ++i) {
      if (!(*item)[i].is_number() || !std::isfinite((*item)[i].get<double>())) {
        throw std::invalid_argument(std::string("'") + key + "' must be an array of 3 finite numbers");
      }
      v[i] = (*item)[i].get<double>();
    }
    value = v;
  }
}

void SettingsReader::refuse_unknown() const {
  std::string unknown;
  for (const auto& [key, item] : settings_.items()) {
    if (!known_.count(key)) unknown += (unknown.empty() ? "'" : ", '") + key + "'";
  }
  if (!unknown.empty()) throw std::invalid_argument("unknown key(s) " + unknown);
}

}  // namespace scancell::drivers
