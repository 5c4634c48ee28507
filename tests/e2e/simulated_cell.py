"""scancell-sim and scancelld with its real drivers, on loopback ports the kernel picks, for end-to-end
tests (run them in a network namespace of their own: the simulated GigE camera needs 127.0.0.1:3956).

    with SimulatedCell(build_dir, source_dir) as cell:
        cell.port, cell.token_file, cell.client(), cell.truth, cell.state_directory
"""
import json
import os
import subprocess
import sys
import tempfile
import time


def wait_text(path, timeout_s=20):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if os.path.exists(path) and os.path.getsize(path) > 0:
            with open(path) as file:
                return file.read()
        time.sleep(0.05)
    raise AssertionError(f"{path} did not appear within {timeout_s} s")


class SimulatedCell:
    def __init__(self, build_dir, source_dir, time_scale=4, keep=False):
        self.build, self.source, self.time_scale = build_dir, source_dir, time_scale
        self.keep = keep or bool(os.environ.get("SCANCELL_KEEP_E2E"))
        sys.path.insert(0, os.path.join(source_dir, "api"))

    def __enter__(self):
        subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
        # Kept (SCANCELL_KEEP_E2E=1): a plain folder, which nothing removes at exit.
        self.directory = None if self.keep else tempfile.TemporaryDirectory(prefix="scancell-e2e-")
        work = self.work = tempfile.mkdtemp(prefix="scancell-e2e-") if self.keep else self.directory.name
        self.sim_log = open(os.path.join(work, "sim.log"), "w")
        self.sim = subprocess.Popen(
            [os.path.join(self.build, "simulators", "scancell-sim"), "--time-scale", str(self.time_scale),
             "--abb-command-port", "0", "--abb-stream-port", "0", "--turntable-port", "0", "--stage-port", "0",
             "--control-port", "0", "--ports-file", os.path.join(work, "ports.json"),
             "--ground-truth", os.path.join(work, "truth")], stdout=self.sim_log, stderr=self.sim_log)
        ports = json.loads(wait_text(os.path.join(work, "ports.json")))
        with open(os.path.join(self.source, "config", "simulated-cell.json")) as file:
            config = json.load(file)
        devices = config["devices"]
        devices["robot"].update({"command_port": ports["abb_command"], "stream_port": ports["abb_stream"]})
        devices["turntable"]["port"] = ports["turntable_modbus"]
        devices["stage"]["port"] = ports["stage_modbus"]
        self.token_file = os.path.join(work, "token")
        config["api"] = {"port": 0, "token_file": self.token_file}
        self.state_directory = config["state_directory"] = os.path.join(work, "state")
        with open(os.path.join(work, "daemon.json"), "w") as file:
            json.dump(config, file)
        self.daemon_log = open(os.path.join(work, "daemon.log"), "w")
        self.daemon = subprocess.Popen(
            [os.path.join(self.build, "src", "daemon", "scancelld"), "--config", os.path.join(work, "daemon.json"),
             "--port-file", os.path.join(work, "port")], stdout=self.daemon_log, stderr=self.daemon_log)
        self.port = int(wait_text(os.path.join(work, "port")))
        wait_text(self.token_file)
        with open(os.path.join(work, "truth", "ground_truth.json")) as file:
            self.truth = json.load(file)
        with self.client() as client:
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                devices = client.status()["devices"]
                if all(devices[d]["state"] == "ready" for d in ("camera", "robot", "turntable", "stage")):
                    break
                time.sleep(0.2)
        return self

    def client(self, timeout_s=30):
        import scancell_client
        with open(self.token_file) as file:
            token = file.readline().strip()
        return scancell_client.ScancellClient(port=self.port, token=token, timeout_s=timeout_s)

    def environment(self):
        """The environment for a script that uses api/scancell_client.py against this cell."""
        return dict(os.environ, SCANCELL_PORT=str(self.port), SCANCELL_TOKEN_FILE=self.token_file)

    def __exit__(self, *exc):
        for process in (self.daemon, self.sim):
            process.terminate()
            process.wait(20)
        for log in (self.daemon_log, self.sim_log):
            log.close()
        if self.keep:
            print("e2e work directory kept:", self.work)
        else:
            self.directory.cleanup()
