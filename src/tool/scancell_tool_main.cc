// scancell-tool: the project's algorithms on files, offline: `scancell-tool <command> [arguments]`.
#include <exception>
#include <iostream>
#include <string>
#include <vector>

#include "tool/tool_arguments.h"
#include "tool/tool_commands.h"

namespace {

void print_help(std::ostream& out) {
  out << "usage: scancell-tool <command> [arguments]\n\ncommands:\n";
  for (const auto& command : scancell::tool::commands()) {
    out << "  " << command.name << " " << command.usage << "\n      " << command.summary << "\n";
  }
  if (scancell::tool::commands().empty()) out << "  (none yet)\n";
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "help") {
    print_help(argc < 2 ? std::cerr : std::cout);
    return argc < 2 ? 2 : 0;
  }
  const std::string name = argv[1];
  for (const auto& command : scancell::tool::commands()) {
    if (name != command.name) continue;
    const std::vector<std::string> arguments(argv + 2, argv + argc);
    try {
      return command.run(arguments);
    } catch (const scancell::tool::HelpRequested& help) {
      std::cout << "usage: scancell-tool " << name << " " << command.usage << "\n    " << command.summary << "\n\n"
                << help.what();
      return 0;
    } catch (const scancell::tool::UsageError& error) {
      std::cerr << "scancell-tool " << name << ": " << error.what() << "\nusage: scancell-tool " << name << " "
                << command.usage << "\n";
      return 2;
    } catch (const std::exception& error) {
      std::cerr << "scancell-tool " << name << ": " << error.what() << "\n";
      return 1;
    }
  }
  std::cerr << "scancell-tool: unknown command '" << name << "'\n";
  print_help(std::cerr);
  return 2;
}
