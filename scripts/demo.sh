#!/usr/bin/env bash
# The demo: installs what is missing, builds, starts scancelld on the simulated-cell config and prints
# its cell.status. (Calibrating and scanning the simulated cell join this as issues 5–7 land.)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
scripts/build.sh
work=$(mktemp -d -t scancell-demo-XXXXXX)
cleanup() {
  [ -n "${daemon_pid:-}" ] && kill "$daemon_pid" 2>/dev/null && wait "$daemon_pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT
build/src/daemon/scancelld --config config/simulated-cell.json --state-dir "$work/state" \
  --port-file "$work/port" 2>"$work/scancelld.log" &
daemon_pid=$!
for _ in $(seq 100); do [ -s "$work/port" ] && break; sleep 0.1; done
if [ ! -s "$work/port" ]; then
  echo "demo: scancelld did not start:" >&2
  cat "$work/scancelld.log" >&2
  exit 1
fi
port=$(cat "$work/port")
echo "scancelld is listening on 127.0.0.1:$port"
/usr/bin/python3 api/scancell_client.py --port "$port" status
