#!/usr/bin/env bash
# Configures and builds scancell in build/ (Release, Ninja). Extra arguments go to `cmake --build`.
# SCANCELL_WERROR=ON|OFF: warnings as errors (CMake's option; off by default, on in CI through scripts/test.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=${SCANCELL_BUILD_JOBS:-$(nproc)}
if [ ! -f build/CMakeCache.txt ]; then
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
if [ -n "${SCANCELL_WERROR:-}" ]; then
  cmake -S . -B build "-DSCANCELL_WERROR=$SCANCELL_WERROR" >/dev/null
fi
cmake --build build -j "$jobs" "$@"
