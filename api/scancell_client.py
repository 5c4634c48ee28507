#!/usr/bin/env python3
"""scancell client: talks JSON-RPC 2.0 (one message per line) to scancelld.

Standard library only; runs on Debian's /usr/bin/python3. Usable as a module (ScancellClient) and as a
command-line script. This first version has `status` and `ping`; jobs, watching and fetching clouds are
issue 8's work and not here yet.

Exit codes: 0 success, 1 the daemon answered with an error, 2 usage error, 3 cannot connect or the
connection broke.
"""
import argparse
import json
import os
import socket
import sys

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 7450
DEFAULT_TOKEN_FILE = "/etc/scancell/token"

EXIT_OK, EXIT_RPC_ERROR, EXIT_USAGE, EXIT_CONNECTION = 0, 1, 2, 3


class RpcError(Exception):
    def __init__(self, error):
        super().__init__(f"{error.get('message', 'error')} (code {error.get('code')})")
        self.code = error.get("code")
        self.data = error.get("data")


class ConnectionFailed(Exception):
    pass


class ScancellClient:
    """A connection to scancelld. Notifications that arrive while waiting for a reply are kept in
    `notifications` (a list of (method, params))."""

    def __init__(self, host=DEFAULT_HOST, port=DEFAULT_PORT, token=None, timeout_s=10.0):
        self.token = token
        self.timeout_s = timeout_s
        self.notifications = []
        self._next_id = 1
        self._buffer = b""
        try:
            self._socket = socket.create_connection((host, port), timeout=timeout_s)
        except OSError as error:
            raise ConnectionFailed(f"cannot connect to scancelld at {host}:{port}: {error}") from None
        hello = self._read_message()
        if hello.get("method") != "server.hello":
            raise ConnectionFailed(f"expected server.hello, got {hello}")
        self.hello = hello.get("params", {})

    def close(self):
        self._socket.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def call(self, method, params=None, needs_token=False):
        params = dict(params or {})
        if needs_token:
            if not self.token:
                raise RpcError({"code": -32005, "message": f"{method} needs a token (--token, SCANCELL_TOKEN "
                                                           f"or {DEFAULT_TOKEN_FILE})"})
            params["token"] = self.token
        request_id = self._next_id
        self._next_id += 1
        line = json.dumps({"jsonrpc": "2.0", "id": request_id, "method": method, "params": params})
        try:
            self._socket.sendall(line.encode() + b"\n")
        except OSError as error:
            raise ConnectionFailed(f"connection to scancelld broke: {error}") from None
        while True:
            message = self._read_message()
            if "id" not in message:
                self.notifications.append((message.get("method"), message.get("params")))
                continue
            if message["id"] != request_id:
                continue
            if "error" in message:
                raise RpcError(message["error"])
            return message.get("result")

    def _read_message(self):
        while b"\n" not in self._buffer:
            try:
                chunk = self._socket.recv(65536)
            except socket.timeout:
                raise ConnectionFailed(f"no answer from scancelld within {self.timeout_s} s") from None
            except OSError as error:
                raise ConnectionFailed(f"connection to scancelld broke: {error}") from None
            if not chunk:
                raise ConnectionFailed("scancelld closed the connection")
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return json.loads(line)


def resolve_token(option):
    if option:
        return option
    if os.environ.get("SCANCELL_TOKEN"):
        return os.environ["SCANCELL_TOKEN"]
    try:
        with open(os.environ.get("SCANCELL_TOKEN_FILE", DEFAULT_TOKEN_FILE)) as file:
            return file.readline().strip() or None
    except OSError:
        return None


def main(argv=None):
    parser = argparse.ArgumentParser(prog="scancell", description="Talk to scancelld.")
    parser.add_argument("--host", default=os.environ.get("SCANCELL_HOST", DEFAULT_HOST))
    parser.add_argument("--port", type=int, default=int(os.environ.get("SCANCELL_PORT", DEFAULT_PORT)))
    parser.add_argument("--token", help="token for state-changing methods (else $SCANCELL_TOKEN or the token file)")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for an answer")
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("status", help="print cell.status")
    commands.add_parser("ping", help="check that the daemon answers")
    args = parser.parse_args(argv)

    try:
        with ScancellClient(args.host, args.port, resolve_token(args.token), args.timeout) as client:
            if args.command == "status":
                print(json.dumps(client.call("cell.status"), indent=2))
            elif args.command == "ping":
                client.call("server.ping")
                print("scancelld answers (protocol %s)" % client.hello.get("protocol_version"))
    except RpcError as error:
        print(f"scancell: {error}", file=sys.stderr)
        return EXIT_RPC_ERROR
    except ConnectionFailed as error:
        print(f"scancell: {error}", file=sys.stderr)
        return EXIT_CONNECTION
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
