#!/usr/bin/env python3
"""The Python client against a real scancelld (started here on a free port with its own state directory).

usage: test_scancell_client.py PATH_TO_SCANCELLD
"""
import io
import json
import os
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
import unittest
import zlib

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "api"))
import scancell_client  # noqa: E402

SCANCELLD = None


class ClientAgainstDaemon(unittest.TestCase):
    # The daemon's HTTP server (config "web"): off here, on in ClientAgainstDaemonWithHttp below.
    WEB = False

    def setUp(self):
        self.directory = tempfile.TemporaryDirectory(prefix="scancell-client-")
        root = self.directory.name
        self.token_file = os.path.join(root, "token")
        config = {"api": {"port": 0, "token_file": self.token_file}, "state_directory": os.path.join(root, "state")}
        if self.WEB:
            config["web"] = {"port": 0}
        with open(os.path.join(root, "config.json"), "w") as file:
            json.dump(config, file)
        self.port_file = os.path.join(root, "port")
        self.log = open(os.path.join(root, "log"), "w")
        self.daemon = subprocess.Popen([SCANCELLD, "--config", os.path.join(root, "config.json"),
                                        "--port-file", self.port_file], stdout=self.log, stderr=self.log)
        deadline = time.monotonic() + 10
        while not os.path.exists(self.port_file) and time.monotonic() < deadline:
            time.sleep(0.02)
        with open(self.port_file) as file:
            self.port = int(file.read())
        self.base = ["--port", str(self.port), "--token-file", self.token_file]

    def tearDown(self):
        self.daemon.terminate()
        self.daemon.wait(10)
        self.log.close()
        self.directory.cleanup()

    def run_client(self, *arguments):
        out, err = io.StringIO(), io.StringIO()
        parser = scancell_client.build_parser()
        args = parser.parse_args(self.base + list(arguments))
        try:
            code = scancell_client.run(args, out, err)
        except scancell_client.RpcError:
            code = scancell_client.EXIT_RPC_ERROR
        return code, out.getvalue(), err.getvalue()

    def test_status_and_ping(self):
        code, out, _ = self.run_client("status")
        self.assertEqual(code, 0)
        self.assertIn("devices", json.loads(out))
        self.assertEqual(self.run_client("ping")[0], 0)

    def test_exit_codes(self):
        self.assertEqual(scancell_client.main(["--port", "1", "status"]), scancell_client.EXIT_CONNECTION)
        self.assertEqual(scancell_client.main(["--port", str(self.port), "nonsense"]), scancell_client.EXIT_USAGE)
        self.assertEqual(scancell_client.main(["--port", str(self.port), "--token", "wrong", "cancel", "1"]),
                         scancell_client.EXIT_RPC_ERROR)
        job_file = os.path.join(self.directory.name, "job.json")
        with open(job_file, "w") as file:
            json.dump({"kind": "no_such_kind"}, file)
        code, _, _ = self.run_client("submit", job_file)
        self.assertEqual(code, scancell_client.EXIT_RPC_ERROR)
        with open(job_file, "w") as file:
            file.write("{broken")
        self.assertEqual(self.run_client("submit", job_file)[0], scancell_client.EXIT_USAGE)

    def test_lists_are_empty_on_a_new_cell(self):
        self.assertEqual(self.run_client("jobs"), (0, "", ""))
        self.assertEqual(self.run_client("calibrations"), (0, "", ""))
        self.assertEqual(self.run_client("clouds"), (0, "", ""))

    def test_fetch_verifies_and_reassembles_a_cloud(self):
        state = os.path.join(self.directory.name, "state")
        content = bytes((i * 7919) % 251 for i in range(1_200_000))
        with open(os.path.join(state, "clouds", "test.ply"), "wb") as file:
            file.write(content)
        crc = f"{zlib.crc32(content) & 0xffffffff:08x}"
        # The daemon's database is in WAL mode: a second writer here is safe.
        with sqlite3.connect(os.path.join(state, "scancell.db")) as database:
            database.execute("INSERT INTO clouds (path, format, frame, point_count, size_bytes, complete, crc32_hex, "
                             "created_unix_s) VALUES ('clouds/test.ply', 'ply', 'base', 100000, ?, 1, ?, 0)",
                             (len(content), crc))
        output = os.path.join(self.directory.name, "fetched.ply")
        code, out, _ = self.run_client("fetch", "1", "-o", output)
        self.assertEqual(code, 0, out)
        with open(output, "rb") as file:
            self.assertEqual(file.read(), content)
        self.assertIn(crc, out)
        self.assertIn("over http" if self.WEB else "over json-rpc", out)
        # --no-http: cloud.read even when HTTP is on offer.
        code, out, _ = self.run_client("--no-http", "fetch", "1", "-o", output)
        self.assertEqual(code, 0, out)
        self.assertIn("over json-rpc", out)
        # A wrong whole-file checksum is caught, and nothing that looks whole is left behind.
        with sqlite3.connect(os.path.join(state, "scancell.db")) as database:
            database.execute("UPDATE clouds SET crc32_hex = '00000000' WHERE id = 1")
        output2 = os.path.join(self.directory.name, "fetched2.ply")
        code, _, _ = self.run_client_catching("fetch", "1", "-o", output2)
        self.assertEqual(code, scancell_client.EXIT_CHECKSUM)
        self.assertFalse(os.path.exists(output2))
        self.assertFalse(os.path.exists(output2 + ".part"))

    def test_pictures_are_listed_and_fetched_verified(self):
        state = os.path.join(self.directory.name, "state")
        content = bytes((i * 31) % 253 for i in range(700_000))  # more than one chunk
        with open(os.path.join(state, "reports", "job-1-report.png"), "wb") as file:
            file.write(content)
        pictures = [{"name": "report", "path": "reports/job-1-report.png", "bytes": len(content),
                     "crc32": f"{zlib.crc32(content) & 0xffffffff:08x}", "width_px": 1280, "height_px": 960},
                    {"name": "stripe", "error": "the job kept no camera frame"}]
        with sqlite3.connect(os.path.join(state, "scancell.db")) as database:
            database.execute("INSERT INTO jobs (kind, state, request, result, created_unix_s) "
                             "VALUES ('calibrate_tcp', 'succeeded', '{}', ?, 0)", (json.dumps({"pictures": pictures}),))
        code, out, _ = self.run_client("pictures", "1")
        self.assertEqual(code, 0)
        self.assertIn("report: 1280x960 PNG, 700000 bytes", out)
        self.assertIn("stripe: not made (the job kept no camera frame)", out)
        output = os.path.join(self.directory.name, "report.png")
        code, out, _ = self.run_client("fetch-picture", "1", "report", "-o", output)
        self.assertEqual(code, 0, out)
        with open(output, "rb") as file:
            self.assertEqual(file.read(), content)
        folder = os.path.join(self.directory.name, "all")
        os.mkdir(folder)
        code, out, _ = self.run_client("pictures", "1", "-d", folder)
        self.assertEqual(code, 0)
        self.assertEqual(sorted(os.listdir(folder)), ["job-1-report.png"])
        # A picture that was not made, or does not exist, is refused with the daemon's reason.
        code, _, _ = self.run_client("fetch-picture", "1", "stripe", "-o", output)
        self.assertEqual(code, scancell_client.EXIT_RPC_ERROR)
        self.assertEqual(scancell_client.main(["--port", str(self.port), "fetch-picture", "1", "nope", "-o", output]),
                         scancell_client.EXIT_RPC_ERROR)
        # A whole-file checksum that does not match leaves nothing behind.
        pictures[0]["crc32"] = "00000000"
        with sqlite3.connect(os.path.join(state, "scancell.db")) as database:
            database.execute("UPDATE jobs SET result = ? WHERE id = 1", (json.dumps({"pictures": pictures}),))
        output2 = os.path.join(self.directory.name, "report2.png")
        self.assertEqual(self.run_client_catching("fetch-picture", "1", "report", "-o", output2)[0],
                         scancell_client.EXIT_CHECKSUM)
        self.assertFalse(os.path.exists(output2) or os.path.exists(output2 + ".part"))

    def test_fetch_falls_back_to_cloud_read_when_http_fails(self):
        state = os.path.join(self.directory.name, "state")
        content = b"ply\n" + bytes(range(256)) * 100
        with open(os.path.join(state, "clouds", "small.ply"), "wb") as file:
            file.write(content)
        with sqlite3.connect(os.path.join(state, "scancell.db")) as database:
            database.execute("INSERT INTO clouds (path, format, frame, point_count, size_bytes, complete, crc32_hex, "
                             "created_unix_s) VALUES ('clouds/small.ply', 'ply', 'base', 1, ?, 1, ?, 0)",
                             (len(content), f"{zlib.crc32(content) & 0xffffffff:08x}"))
        with socket.socket() as unused:  # a port nobody listens on
            unused.bind(("127.0.0.1", 0))
            dead_port = unused.getsockname()[1]
        with scancell_client.ScancellClient(port=self.port) as client:
            self.assertEqual(client.http_port() is not None, self.WEB)
            client.hello["http_port"] = dead_port
            output = os.path.join(self.directory.name, "small.ply")
            result = client.fetch_cloud(1, output)
            self.assertEqual(result["transport"], "json-rpc")
            self.assertIn(str(dead_port), client.http_fallback_reason)
            with open(output, "rb") as file:
                self.assertEqual(file.read(), content)

    def run_client_catching(self, *arguments):
        try:
            return self.run_client(*arguments)
        except scancell_client.ChecksumMismatch:
            return scancell_client.EXIT_CHECKSUM, "", ""

    def test_progress_line_formats(self):
        record = {"id": 3, "kind": "scan", "state": "running",
                  "progress": {"fraction": 0.25, "stage": "table 120°, pass 2 of 4", "eta_s": 95}}
        self.assertEqual(scancell_client.progress_line(record),
                         "job 3 scan: running  25.0% table 120°, pass 2 of 4, 1m35s left")
        waiting = {"id": 4, "kind": "calibrate_turntable", "state": "waiting_for_operator", "progress": {},
                   "message": "raise the sphere"}
        self.assertIn("operator: raise the sphere (then: resume 4)", scancell_client.progress_line(waiting))



class ClientAgainstDaemonWithHttp(ClientAgainstDaemon):
    """The same, with the daemon's HTTP server on: clouds and pictures come over HTTP, checked the same way."""
    WEB = True

if __name__ == "__main__":
    SCANCELLD = sys.argv.pop(1)
    unittest.main(verbosity=2)
