#!/usr/bin/env bash
# Scans an object with the active calibrations and fetches the result: the cloud (binary PLY, checksum
# verified) and the job's pictures (scan preview, a camera frame with its stripe).
#
# usage: examples/scan_object.sh OUTPUT_DIR [SCAN_JOB.json]   (default config/examples/scan_mould.json: a patch
# of the simulated cell's mould from three table angles)
# Connection and exit codes as examples/calibrate_cell.sh. Prints the path of the cloud on success.
set -uo pipefail
source "$(dirname "$0")/common.sh"
usage_unless_arguments 1 "OUTPUT_DIR [SCAN_JOB.json]" "$@"
output=$1
job_file=${2:-$root/config/examples/scan_mould.json}
mkdir -p "$output"

echo "== $(basename "$job_file")" >&2
job=$("${client[@]}" submit "$job_file" --watch --wait-timeout 3600)
code=$?
[ -n "$job" ] && "${client[@]}" job "$job" >"$output/job-$job.json"
if [ $code -ne 0 ]; then
  echo "scan_object: the scan did not succeed (exit $code)${job:+; job record in $output/job-$job.json}" >&2
  exit $code
fi
cloud=$(/usr/bin/python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["result"]["cloud_id"])' "$output/job-$job.json")
"${client[@]}" fetch "$cloud" -o "$output/scan-job-$job.ply" >&2 || exit $?
"${client[@]}" pictures "$job" -d "$output" >&2 || exit $?
echo "$output/scan-job-$job.ply"
