#pragma once
// A child process for integration tests: started with arguments, its stderr sent to a file, stopped
// (SIGTERM, then SIGKILL after a grace period) when the object goes away.
#include <sys/types.h>

#include <chrono>
#include <optional>
#include <string>
#include <vector>

namespace scancell::testing {

class ChildProcess {
 public:
  ChildProcess(const std::vector<std::string>& argv, const std::string& log_path);
  ~ChildProcess();
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  bool running();
  // Sends `signal_number` and waits up to `timeout` for the exit; returns the exit status as from
  // waitpid, or nothing on timeout.
  std::optional<int> signal_and_wait(int signal_number, std::chrono::milliseconds timeout);
  // Waits for an exit without signalling.
  std::optional<int> wait(std::chrono::milliseconds timeout);
  // Resident memory from /proc/PID/status, in kB.
  long resident_kb() const;

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
};

// Waits until `path` exists and holds a complete line; returns its first line, or nothing on timeout.
std::optional<std::string> wait_for_file_line(const std::string& path, std::chrono::milliseconds timeout);

}  // namespace scancell::testing
