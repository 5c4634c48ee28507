#!/usr/bin/env bash
# The demo: installs what is missing, builds, starts the simulated cell (scancell-sim on its default
# loopback ports) and scancelld with its real drivers on config/simulated-cell.json, prints the cell's
# status, then through the API calibrates the cell from scratch (scanner, TCP, camera-to-robot time offset,
# turntable), validates it, scans a patch of the mould from three table angles and fetches its cloud as a
# binary PLY into demo-output/ (or $SCANCELL_DEMO_OUTPUT). Takes about 5 minutes on two cores.
# The browser console is on http://127.0.0.1:7451/ (or $SCANCELL_WEB_PORT) while it runs; with
# --keep-running the demo leaves the cell and the daemon running at the end, until Ctrl-C.
set -euo pipefail
cd "$(dirname "$0")/.."
keep_running=false
for argument in "$@"; do
  case "$argument" in
    --keep-running) keep_running=true ;;
    *) echo "usage: scripts/demo.sh [--keep-running]" >&2; exit 2 ;;
  esac
done
web_port=${SCANCELL_WEB_PORT:-7451}
scripts/setup.sh
scripts/build.sh
work=$(mktemp -d -t scancell-demo-XXXXXX)
cleanup() {
  [ -n "${daemon_pid:-}" ] && kill "$daemon_pid" 2>/dev/null && wait "$daemon_pid" 2>/dev/null
  [ -n "${sim_pid:-}" ] && kill "$sim_pid" 2>/dev/null && wait "$sim_pid" 2>/dev/null
  echo "demo: logs and state were in $work (removed)"
  rm -rf "$work"
}
trap cleanup EXIT
wait_for() { for _ in $(seq 200); do [ -s "$1" ] && return 0; sleep 0.1; done; return 1; }

build/simulators/scancell-sim --time-scale 4 --ports-file "$work/sim-ports.json" >"$work/sim.log" 2>&1 &
sim_pid=$!
if ! wait_for "$work/sim-ports.json"; then
  echo "demo: scancell-sim did not start (are its ports 5000, 5001, 1502-1504, 3956 free?):" >&2
  cat "$work/sim.log" >&2
  exit 1
fi
echo "scancell-sim: $(cat "$work/sim-ports.json")"
# The shipped config, with the API token kept in the demo's folder and the browser console on.
/usr/bin/python3 -c 'import json, sys; c = json.load(open(sys.argv[1])); c["api"]["token_file"] = sys.argv[2]; c["web"] = {"port": int(sys.argv[4])}; json.dump(c, open(sys.argv[3], "w"))' \
  config/simulated-cell.json "$work/token" "$work/scancelld.json" "$web_port"
build/src/daemon/scancelld --config "$work/scancelld.json" --state-dir "$work/state" \
  --port-file "$work/port" 2>"$work/scancelld.log" &
daemon_pid=$!
if ! wait_for "$work/port"; then
  echo "demo: scancelld did not start:" >&2
  cat "$work/scancelld.log" >&2
  exit 1
fi
port=$(cat "$work/port")
echo "scancelld is listening on 127.0.0.1:$port; the console is on http://127.0.0.1:$web_port/ (token: $(head -n1 "$work/token"))"
client=(/usr/bin/python3 api/scancell_client.py --port "$port")
sleep 2  # the supervisor connects the devices
"${client[@]}" status
token_file="$work/token"
for job in calibrate_scanner calibrate_tcp calibrate_time_offset calibrate_turntable validate scan_mould; do
  echo "== config/examples/$job.json"
  "${client[@]}" --token-file "$token_file" submit "config/examples/$job.json" --watch --wait-timeout 900
  "${client[@]}" --token-file "$token_file" jobs --limit 1
done
"${client[@]}" calibrations
# The scan's cloud, checksum verified.
scan_job=$("${client[@]}" --json jobs --limit 1 | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)[0]["id"])')
cloud=$("${client[@]}" job "$scan_job" | /usr/bin/python3 -c 'import json, sys; print(json.load(sys.stdin)["result"]["cloud_id"])')
output=${SCANCELL_DEMO_OUTPUT:-$PWD/demo-output}
mkdir -p "$output"
time "${client[@]}" fetch "$cloud" -o "$output/mould.ply"
echo "demo: the mould's cloud (binary PLY, base frame, mm) is $output/mould.ply"
if $keep_running; then
  echo "demo: open http://127.0.0.1:$web_port/ (token: $(head -n1 "$work/token")); Ctrl-C ends the demo"
  wait "$daemon_pid" || true
fi
