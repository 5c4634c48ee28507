#include "tool/tool_arguments.h"

#include <CLI/CLI.hpp>

namespace scancell::tool {

Arguments::Arguments(const std::vector<std::string>& arguments, const OptionHelp& value_options,
                     const OptionHelp& flag_options) {
  CLI::App app;
  std::map<std::string, CLI::Option*> given_values;
  std::map<std::string, std::string> parsed_values;
  for (const auto& [name, help] : value_options) {
    given_values[name] = app.add_option(name, parsed_values[name], help)->option_text("VALUE");
  }
  std::map<std::string, CLI::Option*> given_flags;
  for (const auto& [name, help] : flag_options) given_flags[name] = app.add_flag(name, help);
  app.add_option("arguments", positional_, "files and other positional arguments");
  // CLI11 takes the arguments in reverse order.
  std::vector<std::string> reversed(arguments.rbegin(), arguments.rend());
  try {
    app.parse(reversed);
  } catch (const CLI::CallForHelp&) {
    throw HelpRequested(app.help());
  } catch (const CLI::ParseError& error) {
    throw UsageError(error.what());
  }
  for (const auto& [name, option] : given_values) {
    if (option->count() > 0) values_[name] = parsed_values[name];
  }
  for (const auto& [name, option] : given_flags) {
    if (option->count() > 0) flags_.insert(name);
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
