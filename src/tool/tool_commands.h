#pragma once
// The table of scancell-tool's subcommands. A subcommand gets its arguments (after its name), writes its
// result to a file or stdout and messages to stderr, and returns the exit code: 0 done, 1 the input could
// not be processed (a clear message says why), 2 a usage error (throw UsageError).

#include <string>
#include <vector>

namespace scancell::tool {

struct Command {
  const char* name;
  const char* usage;    // one line: the arguments
  const char* summary;  // one line: what it does
  int (*run)(const std::vector<std::string>& arguments);
};

const std::vector<Command>& commands();

}  // namespace scancell::tool
