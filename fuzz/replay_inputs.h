#pragma once
// The normal build's replay of saved inputs through a fuzz harness, without libFuzzer: every file named, or
// under a folder named, is one input to LLVMFuzzerTestOneInput. libFuzzer ships such a driver
// (StandaloneFuzzTargetMain.c) only in its sources, not in Debian's packages: hence these few lines, shared by
// the replays of fuzz/.
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <optional>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace scancell::fuzz {

// The number of inputs replayed; nothing (with a message) when a path is neither a file nor a folder.
inline std::optional<std::size_t> replay_inputs(int argc, char** argv) {
  namespace fs = std::filesystem;
  std::size_t count = 0;
  const auto replay = [&count](const fs::path& path) {
    std::ifstream file(path, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(file)), std::istreambuf_iterator<char>());
    LLVMFuzzerTestOneInput(reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
    ++count;
  };
  for (int i = 1; i < argc; ++i) {
    const fs::path path = argv[i];
    if (fs::is_directory(path)) {
      for (const auto& entry : fs::recursive_directory_iterator(path)) {
        if (entry.is_regular_file()) replay(entry.path());
      }
    } else if (fs::is_regular_file(path)) {
      replay(path);
    } else {
      std::fprintf(stderr, "%s: no such file or directory\n", path.c_str());
      return std::nullopt;
    }
  }
  return count;
}

}  // namespace scancell::fuzz
