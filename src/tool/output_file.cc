#include "tool/output_file.h"

#include <fstream>
#include <iostream>
#include <stdexcept>

namespace scancell::tool {

void write_text_output(const std::string& path, const std::string& text) {
  if (path == "-") {
    std::cout << text;
    return;
  }
  std::ofstream out(path);
  out << text;
  if (!out.flush()) throw std::runtime_error("cannot write " + path);
}

}  // namespace scancell::tool
