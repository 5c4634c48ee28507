#pragma once
// Text results of the subcommands: to a file, or to stdout for "-".
#include <string>

namespace scancell::tool {

// Throws std::runtime_error when the file cannot be written.
void write_text_output(const std::string& path, const std::string& text);

}  // namespace scancell::tool
