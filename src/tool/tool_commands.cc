#include "tool/tool_commands.h"

namespace scancell::tool {

// Declared here, defined in the subcommand's own file (e.g. stripe_command.cc).
// (Issues 3 and 4 add their subcommands to this list.)

const std::vector<Command>& commands() {
  static const std::vector<Command> table = {};
  return table;
}

}  // namespace scancell::tool
