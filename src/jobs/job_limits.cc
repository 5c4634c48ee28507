#include "jobs/job_limits.h"

#include <nlohmann/json.hpp>

#include "jobs/job_runner.h"

namespace scancell::jobs::limits {
namespace {

using Json = nlohmann::json;

// base's readers refuse with SettingsError; a request's refusal is an InvalidJob with the same text.
}  // namespace

template <typename Read>
auto as_invalid_job(Read read) {
  try {
    return read();
  } catch (const base::SettingsError& error) {
    throw InvalidJob(error.what());
  }
}

double number_value(const Json& value, const std::string& name, NumberRange range, const char* unit) {
  return as_invalid_job([&] { return base::read_number(value, name, range, unit); });
}

double number_field(const Json& request, const char* field, NumberRange range, double fallback, const char* unit,
                    const std::string& where) {
  if (!request.is_object() || !request.contains(field)) return fallback;
  return number_value(request[field], base::json_path(where, field), range, unit);
}

std::int64_t integer_field(const Json& request, const char* field, IntegerRange range, std::int64_t fallback,
                           const std::string& where) {
  if (!request.is_object() || !request.contains(field)) return fallback;
  return as_invalid_job([&] { return base::read_integer(request[field], base::json_path(where, field), range); });
}

std::optional<std::vector<double>> number_list_field(const Json& request, const char* field, CountRange count,
                                                     NumberRange range, const char* unit) {
  if (!request.is_object() || !request.contains(field)) return std::nullopt;
  return as_invalid_job([&] {
    std::vector<double> numbers;
    base::SettingsReader(request).numbers(field, numbers, count, range, unit);
    return numbers;
  });
}

double speed_field(const Json& request, const char* field, double max_speed_mm_s, double fallback,
                   const std::string& where) {
  return number_field(request, field, {kMinLinearSpeedMmS, max_speed_mm_s}, fallback, "mm/s", where);
}

}  // namespace scancell::jobs::limits
