#!/usr/bin/env bash
# ThreadSanitizer over scancell's threaded parts, in build-tsan: the profile pipeline (scan), the job runner,
# the device supervisor (the simulated-cell job tests run it beside the runner, as scancelld does, and the
# camera preview), the JSON-RPC server, the web console's server, and the camera driver's threads (grab
# thread, keep-alive, the stream released on its own thread) with the frame path. Extra arguments go to
# ctest instead of the default selection.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -eq 0 ]; then
  set -- -R '^(ProfilePipeline|JobRunnerTest|SimulatedCellJobs|EachDevice/DeviceDropDuringAJob|ServerFixture|WebServerTest|AravisCameraSimulator|GvcpMonitorProbe|CameraFramePath)\.'
fi
# The test binaries of those tests (the rest of the project is not needed for them).
export SCANCELL_BUILD_TARGETS=${SCANCELL_BUILD_TARGETS:-scan_tests jobs_tests api_tests web_tests drivers_simulator_tests drivers_tests}
exec scripts/sanitize.sh thread "$@"
