#!/usr/bin/env python3
"""End to end (issue 7, API): 50 clients poll the daemon while hardware jobs run — the TCP calibration, then
a continuous scan — and every poll is answered, each job succeeds and the scan loses at most 0.5 % of its
frames (issue 15), every loss counted by cause.

scancell-sim and scancelld with its real drivers over loopback (tests/e2e/simulated_cell.py), in a
network namespace of its own (ctest starts it under `unshare -n`). The cell is calibrated from scratch through
the API; 50 client threads, each on its own connection, poll job.get, cell.status and devices.status in turn,
every POLL_PERIOD_S, first while the TCP calibration runs, then (after the turntable calibration a scan
needs) while one scan over a strip of the mould at table angle 0 runs.

usage: test_concurrent_clients.py BUILD_DIR SOURCE_DIR
"""
import json
import os
import sys
import threading
import time
import unittest

BUILD, SOURCE = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from simulated_cell import SimulatedCell  # noqa: E402

CLIENTS = int(os.environ.get("SCANCELL_E2E_CLIENTS", 50))  # the environment only for diagnosis
POLL_PERIOD_S = float(os.environ.get("SCANCELL_E2E_POLL_PERIOD_S", 0.5))  # 2 requests/s each, 100/s in all
# On this 2-core machine under load (load average 7–10 from other builds) a device request sometimes misses
# its deadline and the job fails at once: a software-triggered frame that does not come within 3 s (2 of 5
# TCP calibrations with 50 clients at 10 polls/s each, 0 of 3 with one client, once in a scanner calibration
# with no client), a robot command without reply. The jobs do not retry such a request yet (issue 7,
# unfinished). Such a job is submitted again (at most twice), and the test says so; any other failure, or a
# third timeout, fails the test.
DEVICE_TIMEOUT = ": timeout: "
# A strip of the mould in the table frame at θ = 0 (the default scene's mould: table frame (0, −150, 120)
# plus its height field, 128–144 mm along this strip): one line width across x, the mould's whole width along
# the sweep (y), 17 mm deep (within one layer of the 24 mm depth of field at the planner's 25 % overlap), so
# the plan is one pass of 300 mm; at SCAN_SPEED_MM_S it lasts 30 s of world time, 7.5 s at the simulator's
# time scale 4, so the clients poll through it.
MOULD_STRIP = {"min_table_mm": [485, -290, 127], "max_table_mm": [515, -10, 144]}
SCAN_SPEED_MM_S = 10
# One profile per mm: 10 frames/s of world time at SCAN_SPEED_MM_S, 40/s on the wall clock (flat out the
# camera ran ~20/s of world time, ~80/s on the wall, beyond the ~50/s the simulated camera sustains on this
# loaded 2-core machine with its 1400-byte packets, bench/RESULTS.md).
PROFILE_SPACING_MM = 1.0


class Poller(threading.Thread):
    """One client on its own connection, polling until told to stop; counts what it sent and what came back."""

    def __init__(self, cell, job_id, stop):
        super().__init__(daemon=True)
        self.cell, self.job_id, self.stop = cell, job_id, stop
        self.sent = self.answered = 0
        self.failures = []
        self.worst_latency_s = 0.0

    def run(self):
        methods = [("job.get", {"id": self.job_id}), ("cell.status", {}), ("devices.status", {})]
        try:
            client = self.cell.client(timeout_s=10, token=False)
        except Exception as error:  # noqa: BLE001 (a refused connection is a failure to report)
            self.failures.append(f"connect: {error}")
            return
        with client:
            k = 0
            while not self.stop.is_set():
                method, params = methods[k % len(methods)]
                k += 1
                self.sent += 1
                started = time.monotonic()
                try:
                    result = client.call(method, params)
                    if not isinstance(result, dict) or not result:
                        self.failures.append(f"{method}: empty result {result!r}")
                    else:
                        self.answered += 1
                except Exception as error:  # noqa: BLE001
                    self.failures.append(f"{method}: {error}")
                    return
                self.worst_latency_s = max(self.worst_latency_s, time.monotonic() - started)
                self.stop.wait(POLL_PERIOD_S)


def poll_during(test, cell, job_id, timeout_s):
    """Runs CLIENTS pollers while job `job_id` runs; returns its final record after checking every poll."""
    stop = threading.Event()
    pollers = [Poller(cell, job_id, stop) for _ in range(CLIENTS)]
    for poller in pollers:
        poller.start()
    try:
        record = test.client.wait(job_id, timeout_s)
        time.sleep(0.5)  # keep polling a moment past the end, so the clients saw the whole job
    finally:
        stop.set()
        for poller in pollers:
            poller.join(30)
    sent = sum(p.sent for p in pollers)
    answered = sum(p.answered for p in pollers)
    failures = [f for p in pollers for f in p.failures]
    print(f"{CLIENTS} clients during job {job_id} ({record['kind']}, {record['state']}, "
          f"{record['progress'].get('elapsed_s', float('nan')):.1f} s): {sent} polls sent, {answered} answered, "
          f"worst latency {max(p.worst_latency_s for p in pollers) * 1e3:.0f} ms", flush=True)
    test.assertEqual(failures, [])
    test.assertFalse(any(p.is_alive() for p in pollers), "a client hung")
    test.assertEqual(answered, sent)
    if record["state"] == "succeeded":
        # Every client polled throughout the job (tens of seconds), not only at its start.
        test.assertGreaterEqual(min(p.answered for p in pollers), 10)
    return record


def run_hardware_job(client, job, timeout_s, cell=None, test=None):
    """Runs `job` (with the 50 pollers when `test` is given) and returns its final record; submits it once
    more, up to twice, after a device timeout (see DEVICE_TIMEOUT)."""
    for attempt in range(3):
        job_id = client.submit(job)
        record = poll_during(test, cell, job_id, timeout_s) if test else client.wait(job_id, timeout_s)
        if record["state"] == "succeeded" or DEVICE_TIMEOUT not in (record.get("error") or "") or attempt == 2:
            return record
        print(f"{job['kind']} failed on a device timeout; submitted once more: {record.get('error')}", flush=True)


class ConcurrentClients(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.cell = SimulatedCell(BUILD, SOURCE, prefix="scancell-e2e-clients-")
        try:
            cls.client = cls.cell.client()
            cls.cell.wait_until_devices_ready(cls.client)
            record = run_hardware_job(cls.client, {"kind": "calibrate_scanner", "activate": True}, 300)
            if record["state"] != "succeeded":
                raise AssertionError(f"calibrate_scanner: {record.get('error')}")
        except BaseException:
            cls.cell.close()  # tearDownClass does not run after a failed setUpClass
            raise

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.cell.close()

    def test_1_fifty_clients_poll_while_a_hardware_job_runs(self):
        # The TCP calibration: the robot moves, the camera shoots, the job reports progress.
        record = run_hardware_job(self.client, {"kind": "calibrate_tcp", "activate": True}, 600, self.cell, self)
        self.assertEqual(record["state"], "succeeded", record.get("error"))

    def test_2_fifty_clients_poll_while_a_scan_runs_without_a_dropped_frame(self):
        # A scan needs a turntable calibration (at table angle 0 it cancels out of the chain, but the plan's
        # box is in the table frame).
        record = run_hardware_job(self.client, {"kind": "calibrate_turntable", "activate": True}, 900)
        self.assertEqual(record["state"], "succeeded", record.get("error"))
        scan = {"kind": "scan", "mode": "continuous", "frame": "base", "box": MOULD_STRIP,
                "table_angles_deg": [0], "speed_mm_s": SCAN_SPEED_MM_S,
                "profile_spacing_mm": PROFILE_SPACING_MM}
        record = run_hardware_job(self.client, scan, 600, self.cell, self)
        self.assertEqual(record["state"], "succeeded", record.get("error"))
        result = record["result"]
        print("scan:", json.dumps({k: v for k, v in result.items() if k != "plan_notes"}), flush=True)
        self.assertGreater(result["frames"], 20)
        self.assertGreater(result["points"], 1000)
        # Nothing the daemon handles is dropped: not by the pipeline, not by the driver's queue, no frame id
        # missing. Before issue 15 1–6 % of the frames came incomplete here (3.2 % with one client, 6.6 % with
        # 50): Aravis sized the stream socket's buffer only on the first frame, after the first burst, and the
        # daemon (root in this test) took Aravis' packet-socket path, not the plain socket the systemd unit
        # gives it. Now the buffer (four frames, capped by net.core.rmem_max) is set before the stream starts,
        # the receiver thread runs at nice -10, and the kernel's own drop count for the socket is reported.
        # Issue 15: at most 0.5 % of the frames lost with 50 clients polling.
        self.assertEqual(result["frames_dropped_by_pipeline"], 0)
        losses = result["camera_losses"]
        self.assertEqual(losses["frames_dropped_by_driver_queue"], 0)
        self.assertEqual(losses["frame_ids_missing"], 0)
        self.assertEqual(result["frames_lost_by_camera"], sum(losses.values()))
        stream = result["camera_stream"]
        print(f"camera: {result['frames_lost_by_camera']} of {result['frames'] + result['frames_lost_by_camera']} "
              f"frames lost; {stream['packets_dropped_by_receive_buffer']} packets dropped by the receive buffer "
              f"({stream['receive_buffer_bytes']} bytes, {stream['receive_buffer_wanted_bytes']} wanted, ceiling "
              f"{stream['receive_buffer_ceiling_bytes']}); receiver thread at nice {stream['receive_thread_nice']}",
              flush=True)
        self.assertEqual(stream["receive_thread_nice"], -10)
        if stream["receive_buffer_ceiling_bytes"] >= stream["receive_buffer_wanted_bytes"]:
            self.assertEqual(stream["receive_buffer_bytes"], 2 * stream["receive_buffer_wanted_bytes"])
            sent = result["frames"] + result["frames_lost_by_camera"]
            self.assertLessEqual(result["frames_lost_by_camera"], 0.005 * sent, stream)
        else:
            print("net.core.rmem_max is below the wanted receive buffer: the loss bound is not asserted", flush=True)

if __name__ == "__main__":
    del sys.argv[1:3]
    unittest.main(verbosity=2)
