# Shared by the example scripts: the repository's folders and the client, run with Debian's python3.
# Sourced, not run: `source "$(dirname "$0")/common.sh"`.
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
client=(/usr/bin/python3 "$root/api/scancell_client.py" --timeout 30)

# usage_unless_arguments COUNT USAGE "$@": exits 2 with the usage when fewer arguments were given.
usage_unless_arguments() {
  local count=$1 usage=$2
  shift 2
  if [ $# -lt "$count" ]; then
    echo "usage: $0 $usage" >&2
    exit 2
  fi
}
