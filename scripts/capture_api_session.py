#!/usr/bin/env python3
"""Captures a real API session against the simulated cell, for the worked example in api/PROTOCOL.md:
starts scancell-sim and scancelld (tests/e2e/simulated_cell.py), calibrates the scanner and the TCP through
the client while logging every line on the wire, and prints the exchanges as Markdown (long values such
as base64 data, stripe lists and pose lists shortened, the token replaced by <token>).

usage: unshare -n /usr/bin/python3 scripts/capture_api_session.py BUILD_DIR > session.md
(its own network namespace: the simulated camera needs 127.0.0.1:3956 to itself)
"""
import json
import os
import sys
import time

SOURCE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(SOURCE, "tests", "e2e"))
sys.path.insert(0, os.path.join(SOURCE, "api"))
from simulated_cell import SimulatedCell  # noqa: E402
import scancell_client  # noqa: E402

wire = []  # ("→"|"←", text)


class LoggingClient(scancell_client.ScancellClient):
    def _read_message(self):
        message = super()._read_message()
        wire.append(("←", message))
        return message


class LoggingSocket:
    """The client's socket, logging each request line it sends."""

    def __init__(self, inner):
        self.inner = inner

    def sendall(self, data):
        wire.append(("→", json.loads(data)))
        return self.inner.sendall(data)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def shorten(value, token):
    if isinstance(value, dict):
        return {k: ("<token>" if k == "token" else shorten(v, token)) for k, v in value.items()}
    if isinstance(value, list):
        if len(value) > 6:
            return [shorten(v, token) for v in value[:3]] + [f"… {len(value) - 3} more"]
        return [shorten(v, token) for v in value]
    if isinstance(value, str) and len(value) > 160:
        return value[:60] + f"… ({len(value)} characters)"
    return value


def main():
    build = sys.argv[1]
    with SimulatedCell(build, SOURCE) as cell:
        with open(cell.token_file) as file:
            token = file.readline().strip()
        client = LoggingClient(port=cell.port, token=token, timeout_s=30)
        client._socket = LoggingSocket(client._socket)
        sections = []

        def section(title):
            sections.append((title, len(wire)))

        sections.append(("Connect: the daemon speaks first", 0))
        section("Is it there, and what is the cell's state?")
        client.call("server.ping")
        client.status()
        section("A typo is refused, and nothing is stored")
        try:
            client.submit({"kind": "calibrate_scanner", "stage_position_mm": [0, 6, 12]})
        except scancell_client.RpcError:
            pass
        section("A scan before the cell is calibrated is refused")
        try:
            client.submit({"kind": "scan", "box": {"min_table_mm": [-50, -50, 0], "max_table_mm": [50, 50, 80]}})
        except scancell_client.RpcError:
            pass
        section("Calibrate the scanner (progress arrives as job.changed notifications; job.get polls)")
        job = client.submit({"kind": "calibrate_scanner", "activate": True})
        record = client.wait(job, 600, poll_s=2.0)
        section("Its pictures, and the first chunk of one")
        pictures = client.pictures(job)
        client.call("picture.read", {"job_id": job, "name": "report", "offset": 0, "length": 65536})
        section("Calibrate the TCP with the new scanner calibration")
        job = client.submit({"kind": "calibrate_tcp", "activate": True})
        record = client.wait(job, 900, poll_s=5.0)
        section("The calibrations now active")
        client.calibrations()
        client.status()
        client.close()

    # Print: within each section, keep the first two job.get polls and the last, and a few notifications.
    print("<!-- captured by scripts/capture_api_session.py on", time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
          "-->")
    bounds = [start for _, start in sections] + [len(wire)]
    for (title, start), end in zip(sections, bounds[1:]):
        print(f"\n#### {title}\n```")
        lines = wire[start:end]
        poll_ids = [m["id"] for d, m in lines if d == "→" and m.get("method") == "job.get"]
        dropped_ids = set(poll_ids[2:-1])
        notifications = {}
        skipped = 0
        for direction, message in lines:
            if message.get("id") in dropped_ids:
                skipped += 1
                continue
            if "id" not in message and message.get("method") != "server.hello":
                method = message.get("method")
                notifications[method] = notifications.get(method, 0) + 1
                if notifications[method] > 2:
                    skipped += 1
                    continue
            print(direction, json.dumps(shorten(message, token), ensure_ascii=False))
        if skipped:
            print(f"   ({skipped} more messages like these left out: job.get polls and notifications)")
        print("```")
    return 0


if __name__ == "__main__":
    sys.exit(main())
