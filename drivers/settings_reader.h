#pragma once
// Reads a driver's settings object (the device's config section without "driver") key by key with type
// and range checks, so every driver refuses a bad value with a message naming the key, and refuses keys
// it does not know (a typo in a device section must not silently leave a default in force).

#include <array>
#include <cstdint>
#include <optional>
#include <set>
#include <string>

#include <nlohmann/json.hpp>

namespace scancell::drivers {

class SettingsReader {
 public:
  explicit SettingsReader(const nlohmann::json& settings);

  // Each leaves `value` alone when the key is absent; throws std::invalid_argument on a wrong type or a
  // value outside [minimum, maximum].
  void text(const char* key, std::string& value);
  void flag(const char* key, bool& value);
  void integer(const char* key, int& value, long long minimum, long long maximum);
  void port(const char* key, std::uint16_t& value);
  void number(const char* key, double& value, double minimum, double maximum);
  void vector3(const char* key, std::optional<std::array<double, 3>>& value);
  // The raw value of a key (nullptr when absent), marked as known.
  const nlohmann::json* raw(const char* key);

  // Throws std::invalid_argument listing the keys no reader asked for.
  void refuse_unknown() const;

 private:
  const nlohmann::json* find(const char* key);
  const nlohmann::json& settings_;
  std::set<std::string> known_;
};

}  // namespace scancell::drivers
