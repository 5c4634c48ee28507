#!/usr/bin/env python3
"""The three programs' command lines (CLI11, issue 17): --help prints each one's options and exits 0; a bad
value or an unknown option exits 2 naming it, before anything starts.
usage: test_command_lines.py BUILD_DIR"""
import os
import subprocess
import sys

build = sys.argv[1]
programs = {
    "scancelld": os.path.join(build, "src", "daemon", "scancelld"),
    "scancell-sim": os.path.join(build, "simulators", "scancell-sim"),
    "scancell-tool": os.path.join(build, "src", "tool", "scancell-tool"),
}
failures = []


def run(name, *arguments):
    return subprocess.run([programs[name], *arguments], capture_output=True, text=True, timeout=60)


def expect(name, arguments, code, *needles):
    result = run(name, *arguments)
    text = result.stdout + result.stderr
    if result.returncode != code:
        failures.append(f"{name} {' '.join(arguments)}: exit {result.returncode}, expected {code}: {text[:400]}")
        return
    for needle in needles:
        if needle not in text:
            failures.append(f"{name} {' '.join(arguments)}: '{needle}' not in: {text[:400]}")


# --help: every option of today's command lines is listed.
expect("scancelld", ["--help"], 0, "--config", "--port", "--port-file", "--state-dir", "--log-level", "--version")
expect("scancelld", ["--version"], 0, "scancelld 0.")
expect("scancell-sim", ["--help"], 0, "--scene", "--time-scale", "--seed", "--abb-command-port", "--turntable-port",
       "--no-camera", "--ports-file", "--ground-truth", "--fault")
expect("scancell-tool", ["--help"], 0, "fit-sphere", "calibrate-tcp", "stripe")
expect("scancell-tool", ["fit-sphere", "--help"], 0, "usage: scancell-tool fit-sphere", "--radius-mm", "--output")
expect("scancell-tool", ["stripe", "--help"], 0, "--window", "--mono16-scale")

# Value checks and unknown options: exit 2 with the offending name.
expect("scancelld", ["--port", "70000"], 2, "--port")
expect("scancelld", ["--port", "abc"], 2, "--port")
expect("scancelld", ["--log-level", "loud"], 2, "--log-level")
expect("scancelld", ["--bogus"], 2, "--bogus")
expect("scancelld", ["--config"], 2, "--config")
expect("scancell-sim", ["--turntable-port", "-1"], 2, "--turntable-port")
expect("scancell-sim", ["--time-scale", "0"], 2, "--time-scale")
expect("scancell-sim", ["--bogus"], 2, "--bogus")
expect("scancell-tool", ["fit-sphere", "--bogus", "x.ply"], 2, "--bogus", "usage: scancell-tool fit-sphere")
expect("scancell-tool", ["fit-sphere", "--radius-mm", "ten", "x.ply"], 2, "--radius-mm")
expect("scancell-tool", ["fit-sphere", "cloud.ply", "--output"], 2, "--output")
expect("scancell-tool", ["no-such-command"], 2, "unknown command")

if failures:
    print("\n".join(failures))
    sys.exit(1)
print("command lines: all checks passed")
