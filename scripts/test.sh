#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds, runs every test (in parallel); then the C++ tests
# again under ASan + UBSan in build-asan, with the fuzzer's 60 s run (scripts/sanitize.sh address; issue 14).
# SCANCELL_SKIP_SANITIZERS=1 runs the first part only (a quick local run; CI runs both).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
# CI holds the code to -Werror (GCC); a plain build does not.
SCANCELL_WERROR=ON scripts/build.sh
ctest --test-dir build -j "${SCANCELL_TEST_JOBS:-$(nproc)}" --output-on-failure --timeout 900
if [ "${SCANCELL_SKIP_SANITIZERS:-0}" != 1 ]; then
  scripts/sanitize.sh address
fi
