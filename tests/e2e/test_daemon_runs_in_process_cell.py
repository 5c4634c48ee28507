#!/usr/bin/env python3
"""scancelld with the whole simulated cell inside it (every device's driver "simulated",
config/simulated-in-process.json), driven through the API by the Python client: the devices come up, and the
whole calibration chain from scratch and a scan of the mould run and are scored against the simulator's
ground truth (written by scancell-sim for the same built-in scene) by the same steps and bounds as the
socket test (cell_calibration_steps.py). No sockets but the API's, so no network namespace is needed.

usage: test_daemon_runs_in_process_cell.py BUILD_DIR SOURCE_DIR
"""
import json
import os
import subprocess
import sys
import tempfile
import time
import unittest

BUILD, SOURCE = sys.argv[1], sys.argv[2]
sys.path.insert(0, os.path.join(SOURCE, "api"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import scancell_client  # noqa: E402
from simulated_cell import wait_text  # noqa: E402
from cell_calibration_steps import CalibrationSteps  # noqa: E402

TIME_SCALE = 10.0


class DaemonRunsTheInProcessCell(CalibrationSteps, unittest.TestCase):
    done = set()

    @classmethod
    def setUpClass(cls):
        cls.directory = tempfile.TemporaryDirectory(prefix="scancell-in-process-")
        work = cls.work = cls.directory.name
        # The ground truth of the built-in scene, from the simulator (servers on free ports, no camera).
        sim = subprocess.Popen(
            [os.path.join(BUILD, "simulators", "scancell-sim"), "--no-camera", "--abb-command-port", "0",
             "--abb-stream-port", "0", "--turntable-port", "0", "--stage-port", "0", "--control-port", "0",
             "--ports-file", os.path.join(work, "ports.json"), "--ground-truth", os.path.join(work, "truth")],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            wait_text(os.path.join(work, "ports.json"))
            cls.truth = json.loads(wait_text(os.path.join(work, "truth", "ground_truth.json")))
        finally:
            sim.terminate()
            sim.wait(20)
        with open(os.path.join(SOURCE, "config", "simulated-in-process.json")) as file:
            config = json.load(file)
        for device in config["devices"].values():
            device["time_scale"] = TIME_SCALE
        config["api"] = {"port": 0, "token_file": os.path.join(work, "token")}
        config["state_directory"] = os.path.join(work, "state")
        with open(os.path.join(work, "daemon.json"), "w") as file:
            json.dump(config, file)
        cls.daemon_log = open(os.path.join(work, "daemon.log"), "w")
        cls.daemon = subprocess.Popen(
            [os.path.join(BUILD, "src", "daemon", "scancelld"), "--config", os.path.join(work, "daemon.json"),
             "--port-file", os.path.join(work, "port")], stdout=cls.daemon_log, stderr=cls.daemon_log)
        port = int(wait_text(os.path.join(work, "port")))
        with open(os.path.join(work, "token")) as file:
            token = file.readline().strip()
        cls.client = scancell_client.ScancellClient(port=port, token=token, timeout_s=30)

    @classmethod
    def tearDownClass(cls):
        cls.client.close()
        cls.daemon.terminate()
        cls.daemon.wait(20)
        cls.daemon_log.close()
        cls.directory.cleanup()

    def test_0_devices_come_up(self):
        deadline = time.monotonic() + 20
        devices = {}
        while time.monotonic() < deadline:
            devices = self.client.status()["devices"]
            if all(devices[d]["state"] == "ready" for d in ("camera", "robot", "turntable", "stage")):
                break
            time.sleep(0.1)
        for name in ("camera", "robot", "turntable", "stage"):
            self.assertEqual(devices[name]["state"], "ready", devices)
            self.assertEqual(devices[name]["driver"], "simulated")


if __name__ == "__main__":
    del sys.argv[1:3]
    unittest.main(verbosity=2)
