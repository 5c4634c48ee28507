#include "tool/tool_arguments.h"

namespace scancell::tool {

Arguments::Arguments(const std::vector<std::string>& arguments, const std::set<std::string>& value_options,
                     const std::set<std::string>& flag_options) {
  for (std::size_t i = 0; i < arguments.size(); ++i) {
    const std::string& argument = arguments[i];
    if (argument.rfind("--", 0) == 0) {
      if (value_options.count(argument)) {
        if (i + 1 >= arguments.size()) throw UsageError(argument + " needs a value");
        values_[argument] = arguments[++i];
      } else if (flag_options.count(argument)) {
        flags_.insert(argument);
      } else {
        throw UsageError("unknown option " + argument);
      }
    } else {
      positional_.push_back(argument);
    }
  }
}

std::optional<std::string> Arguments::value(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

std::string Arguments::required(const std::string& name) const {
  auto found = value(name);
  if (!found) throw UsageError(name + " is required");
  return *found;
}

double Arguments::number(const std::string& name, double default_value) const {
  const auto text = value(name);
  if (!text) return default_value;
  try {
    std::size_t used = 0;
    const double number = std::stod(*text, &used);
    if (used != text->size()) throw std::invalid_argument(*text);
    return number;
  } catch (const std::exception&) {
    throw UsageError(name + " takes a number, not '" + *text + "'");
  }
}

}  // namespace scancell::tool
