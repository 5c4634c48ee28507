#!/usr/bin/env bash
# Every C++ source the repository tracks is as .clang-format lays it out (clang-format 14, Debian 12):
# run by the test suite (ctest format.clang_format). To fix: scripts/check_format.sh --fix
set -euo pipefail
cd "$(dirname "$0")/.."
mapfile -t files < <(git ls-files '*.cc' '*.h' '*.cc.in')
if [ "${1:-}" = "--fix" ]; then
  clang-format -i --style=file "${files[@]}"
  exit 0
fi
clang-format --dry-run --Werror --style=file "${files[@]}"
