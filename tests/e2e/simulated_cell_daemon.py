"""scancell-sim and scancelld with its real drivers over loopback, for the end-to-end tests.

Starts the simulated cell on free ports (its GigE camera needs port 3956 on 127.0.0.1 to itself, so the
test runs in a network namespace of its own: tests/e2e/run_in_own_network_namespace.sh), then scancelld on
config/simulated-cell.json pointed at those ports, waits until every device is ready, and hands out clients
holding the daemon's token. Everything lives in a temporary directory, removed at close() unless
$SCANCELL_KEEP_E2E is set.
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time


class SimulatedCellDaemon:
    def __init__(self, build, source, time_scale=4, prefix="scancell-e2e-"):
        sys.path.insert(0, os.path.join(source, "api"))
        import scancell_client  # noqa: E402  (the client the daemon ships)

        self._client_module = scancell_client
        subprocess.run(["ip", "link", "set", "lo", "up"], check=True)
        work = tempfile.mkdtemp(prefix=prefix)
        self.work = work
        self._sim_log = open(os.path.join(work, "sim.log"), "w")
        self.sim = subprocess.Popen(
            [os.path.join(build, "simulators", "scancell-sim"), "--time-scale", str(time_scale),
             "--abb-command-port", "0", "--abb-stream-port", "0", "--turntable-port", "0", "--stage-port", "0",
             "--control-port", "0", "--ports-file", os.path.join(work, "ports.json"),
             "--ground-truth", os.path.join(work, "truth")],
            stdout=self._sim_log, stderr=self._sim_log)
        self.daemon = None
        self._daemon_log = None
        try:
            self._start_daemon(build, source)
        except BaseException:
            self.close()  # the simulator (and a daemon) already run
            raise

    def _start_daemon(self, build, source):
        work = self.work
        ports = json.loads(self.wait_text(os.path.join(work, "ports.json")))
        with open(os.path.join(source, "config", "simulated-cell.json")) as file:
            config = json.load(file)
        devices = config["devices"]
        devices["robot"].update({"command_port": ports["abb_command"], "stream_port": ports["abb_stream"]})
        devices["turntable"]["port"] = ports["turntable_modbus"]
        devices["stage"]["port"] = ports["stage_modbus"]
        config["api"] = {"port": 0, "token_file": os.path.join(work, "token")}
        config["state_directory"] = os.path.join(work, "state")
        with open(os.path.join(work, "daemon.json"), "w") as file:
            json.dump(config, file)
        self._daemon_log = open(os.path.join(work, "daemon.log"), "w")
        self.daemon = subprocess.Popen(
            [os.path.join(build, "src", "daemon", "scancelld"), "--config", os.path.join(work, "daemon.json"),
             "--port-file", os.path.join(work, "port")], stdout=self._daemon_log, stderr=self._daemon_log)
        self.port = int(self.wait_text(os.path.join(work, "port")))
        with open(os.path.join(work, "token")) as file:
            self.token = file.readline().strip()
        with open(os.path.join(work, "truth", "ground_truth.json")) as file:
            self.truth = json.load(file)

    def client(self, timeout_s=30, token=True):
        return self._client_module.ScancellClient(port=self.port, token=self.token if token else None,
                                                  timeout_s=timeout_s)

    def wait_until_devices_ready(self, client, timeout_s=20):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            devices = client.status()["devices"]
            if all(devices[d]["state"] == "ready" for d in ("camera", "robot", "turntable", "stage")):
                return
            time.sleep(0.2)
        raise AssertionError(f"devices not ready after {timeout_s} s: {json.dumps(devices)}")

    def daemon_log(self):
        self._daemon_log.flush()
        with open(os.path.join(self.work, "daemon.log")) as file:
            return file.read()

    def close(self):
        for process in (self.daemon, self.sim):
            if process is None:
                continue
            process.terminate()
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for log in (self._daemon_log, self._sim_log):
            if log:
                log.close()
        if os.environ.get("SCANCELL_KEEP_E2E"):
            print("e2e work directory kept:", self.work)
        else:
            shutil.rmtree(self.work, ignore_errors=True)

    @staticmethod
    def wait_text(path, timeout_s=20):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if os.path.exists(path) and os.path.getsize(path) > 0:
                with open(path) as file:
                    return file.read()
            time.sleep(0.05)
        raise AssertionError(f"{path} did not appear")
