#!/usr/bin/env bash
# Runs a libFuzzer target from the committed seed corpus (fuzz/corpus) for SECONDS (or RUNS inputs with
# --runs N). New inputs go to a temporary corpus, so fuzz/corpus stays as committed; a crash, leak or
# timeout is saved under ARTIFACTS (default: a temporary directory, printed) and fails the run.
# usage: fuzz/run_fuzzer.sh FUZZER SECONDS [--runs N] [--artifacts DIR] [--corpus SEEDS] [extra libFuzzer flags...]
# (--corpus: the seeds, default fuzz/corpus; the HTTP fuzzer's are fuzz/http_corpus)
set -euo pipefail
fuzzer=$1
seconds=$2
shift 2
here=$(cd "$(dirname "$0")" && pwd)
runs=-1
artifacts=""
seeds=$here/corpus
extra=()
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs=$2; shift 2 ;;
    --artifacts) artifacts=$2; shift 2 ;;
    --corpus) seeds=$2; shift 2 ;;
    *) extra+=("$1"); shift ;;
  esac
done
work=$(mktemp -d "${TMPDIR:-/tmp}/scancell-fuzz-XXXXXX")
trap 'rm -rf "$work/corpus"' EXIT
mkdir -p "$work/corpus"
if [ -z "$artifacts" ]; then artifacts="$work/artifacts"; fi
mkdir -p "$artifacts"
# -timeout: an input slower than 60 s is a hang (the harness itself reports every line over 100 ms: a scan
# validation takes seconds today, see fuzz/README.md);
# -rss_limit_mb: the whole process, simulated cell included; -max_len: longer than the 16 KiB line limit
# the harness gives the framer, so too-long lines are reached, and room for deep nesting.
status=0
"$fuzzer" "$work/corpus" "$seeds" -max_total_time="$seconds" -runs="$runs" -timeout=60 \
  -rss_limit_mb=2048 -max_len=65536 -print_final_stats=1 -artifact_prefix="$artifacts/" "${extra[@]}" || status=$?
if [ "$status" -ne 0 ]; then
  echo "run_fuzzer.sh: the fuzzer failed (exit $status); inputs kept in $artifacts:" >&2
  ls -l "$artifacts" >&2
else
  rm -rf "$work"
fi
exit "$status"
