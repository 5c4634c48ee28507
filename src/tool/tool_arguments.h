#pragma once
// Command-line handling shared by scancell-tool's subcommands: `--name value` options, flags and positional
// arguments, parsed by CLI11 (tool_arguments.cc), with a usage error (exit code 2) for anything unknown or
// missing and `--help` on every subcommand. CLI11 stays out of this header: every command includes it.

#include <map>
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

namespace scancell::tool {

// Thrown for a usage error; main prints it with the subcommand's usage and exits 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Thrown for `--help` / `-h`: what() is the options' help text; main prints it with the usage and exits 0.
class HelpRequested : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Each option's name and its one-line help (shown by --help).
using OptionHelp = std::map<std::string, std::string>;

class Arguments {
 public:
  // `value_options` take a value (`--output FILE`), `flag_options` do not (`--json`).
  Arguments(const std::vector<std::string>& arguments, const OptionHelp& value_options,
            const OptionHelp& flag_options = {});

  bool flag(const std::string& name) const { return flags_.count(name) != 0; }
  std::optional<std::string> value(const std::string& name) const;
  std::string required(const std::string& name) const;  // throws UsageError when absent
  double number(const std::string& name, double default_value) const;
  const std::vector<std::string>& positional() const { return positional_; }

 private:
  std::map<std::string, std::string> values_;
  std::set<std::string> flags_;
  std::vector<std::string> positional_;
};

}  // namespace scancell::tool
