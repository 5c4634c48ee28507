#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds, runs every test (in parallel).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
ctest --test-dir build -j "${SCANCELL_TEST_JOBS:-$(nproc)}" --output-on-failure --timeout 900
