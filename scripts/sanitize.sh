#!/usr/bin/env bash
# Builds scancell under a sanitizer in its own build directory and runs C++ tests there.
# usage: scripts/sanitize.sh address|thread [CTEST_ARGS...]
#   address: build-asan, ASan + UBSan (a finding fails the test). With clang and libFuzzer installed (scripts/
#            setup.sh installs them) the build is clang's with SCANCELL_FUZZ=ON, so the same build has the
#            fuzzer; default tests: every C++ test (label cpp_unit) and the fuzzer's short run (label fuzz).
#            Without clang: GCC, the C++ tests only.
#   thread:  build-tsan (clang when installed, else GCC), TSan; scripts/tsan.sh picks the threaded tests.
# Debug at -O1: line numbers in the reports at about half the run time of -O0. No benchmarks. Warnings are
# not errors here (the normal build is the one that holds the code to -Werror with GCC).
# SCANCELL_BUILD_JOBS / SCANCELL_TEST_JOBS: parallelism (default: the number of cores).
# SCANCELL_BUILD_TARGETS: build only these targets (default: everything).
set -euo pipefail
cd "$(dirname "$0")/.."
sanitizer=${1:?usage: scripts/sanitize.sh address|thread [CTEST_ARGS...]}
shift
case "$sanitizer" in
  address) build=build-asan ;;
  thread) build=build-tsan ;;
  *) echo "sanitize.sh: '$sanitizer' is not address or thread" >&2; exit 2 ;;
esac
jobs=${SCANCELL_BUILD_JOBS:-$(nproc)}
test_jobs=${SCANCELL_TEST_JOBS:-$(nproc)}
launcher=()
if command -v ccache >/dev/null 2>&1; then
  launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
fi
compiler=()
fuzz=OFF
if command -v clang++ >/dev/null 2>&1; then
  compiler=(-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++)
  # libFuzzer's runtime (libclang-rt-14-dev); -print-file-name prints the bare name when it is missing.
  if [ "$sanitizer" = address ] && [ -f "$(clang++ -print-file-name=libclang_rt.fuzzer-x86_64.a)" ]; then
    fuzz=ON
  fi
fi
# Line tables only (clang; GCC's -g1): file and line in every report, at a fraction of full -g's build time
# on the 2-core CI machine.
debug_flags="-g1 -O1"
if [ ${#compiler[@]} -gt 0 ]; then debug_flags="-gline-tables-only -O1"; fi
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Debug "-DCMAKE_CXX_FLAGS_DEBUG=$debug_flags" "-DCMAKE_C_FLAGS_DEBUG=$debug_flags" \
        "${compiler[@]}" -DSCANCELL_SANITIZE="$sanitizer" -DSCANCELL_FUZZ="$fuzz" -DSCANCELL_WERROR=OFF \
        -DSCANCELL_BUILD_BENCHMARKS=OFF "${launcher[@]}" >/dev/null
fi
start=$(date +%s)
# SCANCELL_BUILD_TARGETS: build only these (space-separated), e.g. the test binaries a selection needs.
targets=()
for target in ${SCANCELL_BUILD_TARGETS:-}; do targets+=(--target "$target"); done
cmake --build "$build" -j "$jobs" "${targets[@]}"
built=$(date +%s)
echo "sanitize.sh: $build built in $((built - start)) s" >&2

suppressions="$PWD/scripts/sanitizers"
# halt_on_error / abort: a finding ends the test with a failure; the suppressions are for third-party code only.
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:check_initialization_order=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export LSAN_OPTIONS="suppressions=$suppressions/lsan.supp:print_suppressions=0${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$suppressions/ubsan.supp${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$suppressions/tsan.supp${TSAN_OPTIONS:+:$TSAN_OPTIONS}"
# Tests with wall-clock deadlines on the simulated cell stretch them by this (the build runs 3-5x slower).
export SCANCELL_TEST_TIME_SCALE="${SCANCELL_TEST_TIME_SCALE:-4}"
if [ $# -eq 0 ]; then
  # The seeded Monte-Carlo checks of the 1 sigma (hundreds of calibrations each) run in the normal build;
  # under ASan they would take most of CI's budget and exercise nothing the other calibration tests do not.
  # TurntableCalibration.RaisedSingleSphereAndAngleOffsets holds one seeded fit's angle offsets to 0.01 deg:
  # clang at -O1 lands 0.015 deg off where GCC's release build passes (a rounding-level difference in the
  # robust refit; not a sanitizer finding, left for a look: issue 16's note). It runs in the normal build.
  # SimulatedCellJobs.*, EachDevice/DeviceDropDuringAJob.* and AravisCameraSimulator.* run the simulated
  # cell's devices against the drivers' own deadlines (the camera's 1.5 s without a frame, device timeouts):
  # under ASan the simulator renders 3-5x slower and they fail on those deadlines (first full ASan runs,
  # 20 Dec), not on a finding. They
  # run in the normal build and the e2e tests; under a sanitizer they need the simulator's time scale
  # threaded through the drivers' deadlines first (left for issue 17's transports).
  # InProcessCell.RobotStop…At250Hz counts the simulated controller's pose samples per second of its clock
  # (250 ± 10): under ASan the stream falls behind the wall clock and catches up in bursts stamped close
  # together (265 Hz on 22 Dec); the normal build holds it.
  set -- -L 'cpp_unit|fuzz' -E 'UncertaintyMatchesTheSpreadOverSeeds|EveryNoiseRegime|MonteCarlo|RaisedSingleSphereAndAngleOffsets|SimulatedCellJobs|DeviceDropDuringAJob|AravisCameraSimulator|StreamHasMonotonicSamplesAt250Hz'
fi
status=0
ctest --test-dir "$build" -j "$test_jobs" --output-on-failure --timeout 1800 "$@" || status=$?
echo "sanitize.sh: $build tests ran in $(($(date +%s) - built)) s (exit $status)" >&2
exit $status
