// Replays saved inputs through request_path_fuzzer.cc's harness without libFuzzer, in the normal (GCC release)
// build: each file named on the command line, or every file under a directory named there, is one input.
// Exits 1 when any line took more than the harness's 100 ms of CPU time, so the suite holds every input the
// fuzzer ever found slow (fuzz/crashes/) and every seed (fuzz/corpus/) to the daemon's own speed — the
// fuzzer's sanitizer build at -O1 runs the numeric code (planner, kinematics) 20–40× slower than a release
// daemon, so its slow reports are re-measured here. libFuzzer ships such a driver
// (StandaloneFuzzTargetMain.c) only in its sources, not in Debian's packages (fuzz/replay_inputs.h).
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "replay_inputs.h"

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv);
// request_path_fuzzer.cc: the number of lines over the slow limit so far, and the slowest line's CPU time.
std::size_t request_path_slow_lines();
double request_path_slowest_line_s();

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s FILE_OR_DIRECTORY...\n", argv[0]);
    return 2;
  }
  LLVMFuzzerInitialize(&argc, &argv);
  const auto count = scancell::fuzz::replay_inputs(argc, argv);
  if (!count) return 2;
  std::printf("replayed %zu inputs; slowest line %.1f ms of CPU; %zu lines over 100 ms\n", *count,
              request_path_slowest_line_s() * 1e3, request_path_slow_lines());
  return request_path_slow_lines() == 0 ? 0 : 1;
}
