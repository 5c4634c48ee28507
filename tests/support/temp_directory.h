#pragma once
// A fresh directory under $TMPDIR for one test, removed with everything in it at the end.
#include <filesystem>
#include <string>

namespace scancell::testing {

class TempDirectory {
 public:
  explicit TempDirectory(const std::string& prefix = "scancell-test");
  ~TempDirectory();
  TempDirectory(const TempDirectory&) = delete;
  TempDirectory& operator=(const TempDirectory&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

}  // namespace scancell::testing
