"""A planner served as a NeuroNCAP-compatible HTTP model node (DESIGN.md "HTTP model node").

`GET /alive` answers 200 when ready; `POST /reset` with `{}` clears the planner's per-run
state; `POST /infer` takes NeuroNCAP's request and answers its response (see
`bridgead.wire`). Standard library only (`http.server.ThreadingHTTPServer`): the
planner runs under one lock, so concurrent requests never interleave inside it, while
`/alive` keeps answering during a long inference.

A node holds one run's memory, so it can be leased: a client that sends the header
`X-BridgeAD-Lease: TOKEN` with `/reset` owns the node until it posts `/release` or
stops talking to it for `lease_ttl_s`; requests with another token get 409 and go
elsewhere. NeuroNCAP's own client sends no token and is served whenever no lease is
held. The lease lives in the node, so it works across processes and machines.

Bad input (malformed JSON, missing or ill-shaped fields, oversized bodies, images that
are not plain tensors) gets a 4xx with a message naming the problem; the node keeps
serving.
"""

from __future__ import annotations

import json
import sys
import threading
import time
import traceback
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

from bridgead.interface import Planner
from bridgead.wire import WireError, plan_to_response, request_to_observation

LEASE_HEADER = "X-BridgeAD-Lease"
DEFAULT_MAX_BODY_BYTES = 64 * 1024 * 1024   # six 1600x900 images as base64 tensors are ~35 MB
# A lease lapses this long after the holder's last request ended. Within a run requests
# come every planner period (a second or so of wall time); between a worker's runs (its
# no_action reference run) or after its last run the node then frees itself even when
# the client cannot say so (a worker that died, a runner that does not call end_run).
DEFAULT_LEASE_TTL_S = 10.0
WAITING_WINDOW_S = 2.0      # a 409 this recent means a client is still polling for the node


class HttpError(Exception):
    """An answer other than 200: status code and message."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


class ModelNode:
    """The node's state: one planner, its lock, and the lease."""

    def __init__(self, planner: Planner, lease_ttl_s: float = DEFAULT_LEASE_TTL_S,
                 max_body_bytes: int = DEFAULT_MAX_BODY_BYTES) -> None:
        if getattr(planner, "privileged", False):
            raise ValueError(f"planner {planner.name!r} is privileged (needs ground truth), "
                             f"which a model node cannot receive")
        self.planner = planner
        self.lease_ttl_s = float(lease_ttl_s)
        self.max_body_bytes = int(max_body_bytes)
        self._planner_lock = threading.Lock()
        self._lease_lock = threading.Lock()
        self._lease: str | None = None
        self._lease_seen = 0.0
        self._refused_at = -1e9
        self.requests_served = 0

    # --------------------------------------------------------------- lease
    def _claim(self, token: str | None) -> None:
        """Raise 409 when another client holds the node; take or refresh the lease otherwise."""
        with self._lease_lock:
            now = time.monotonic()
            if self._lease is not None and now - self._lease_seen > self.lease_ttl_s:
                self._lease = None   # the holder went quiet: it died or forgot to release
            if self._lease is None:
                # A token takes the free node (on /reset, or on /infer after its lease lapsed
                # unclaimed: nobody reset the memory since). Anonymous clients are served too.
                if token:
                    self._lease, self._lease_seen = token, now
                return
            if token == self._lease:
                self._lease_seen = now
                return
            self._refused_at = now   # someone waits: the holder hands over at its next run
            raise HttpError(409, f"node busy: another run holds it (lease frees after "
                                 f"{self.lease_ttl_s:.0f} s without requests or on /release)")

    def _touch(self, token: str | None) -> None:
        with self._lease_lock:
            if token and token == self._lease:
                self._lease_seen = time.monotonic()

    def _release(self, token: str | None) -> None:
        with self._lease_lock:
            if token and token == self._lease:
                self._lease = None

    @property
    def leased(self) -> bool:
        with self._lease_lock:
            return self._lease is not None and time.monotonic() - self._lease_seen <= self.lease_ttl_s

    # --------------------------------------------------------------- endpoints
    def alive(self) -> dict[str, Any]:
        return {"alive": True, "planner": self.planner.name, "leased": self.leased}

    def reset(self, token: str | None) -> dict[str, Any]:
        self._claim(token)
        with self._planner_lock:
            self.planner.reset()
        return {}

    def infer(self, body: Any, token: str | None) -> dict[str, Any]:
        observation = request_to_observation(body)   # WireError -> 400, before touching the lease
        self._claim(token)
        with self._planner_lock:
            try:
                plan = self.planner.plan(observation)
                plan.validate()
            except Exception as exc:
                traceback.print_exc(file=sys.stderr)
                raise HttpError(500, f"planner {self.planner.name!r} failed: "
                                     f"{type(exc).__name__}: {exc}") from None
            finally:
                self._touch(token)   # a slow inference must not let the lease lapse under it
        self.requests_served += 1
        return plan_to_response(plan)

    def release(self, token: str | None) -> dict[str, Any]:
        """Ends a lease. `waiting` tells the releasing client that another was refused in the
        last few seconds, so it should let that one take the node before leasing it again."""
        self._release(token)
        with self._lease_lock:
            waiting = time.monotonic() - self._refused_at < WAITING_WINDOW_S
        return {"waiting": waiting}


class _Handler(BaseHTTPRequestHandler):
    server: _NodeServer
    protocol_version = "HTTP/1.1"
    timeout = 60   # s a client may take to send its request before the thread gives up

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - stdlib signature
        if self.server.verbose:
            super().log_message(format, *args)

    def _send(self, status: int, payload: dict[str, Any], close: bool = False) -> None:
        data = json.dumps(payload).encode("utf-8")
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        if close:
            self.send_header("Connection", "close")
            self.close_connection = True
        self.end_headers()
        self.wfile.write(data)

    def _read_json(self) -> Any:
        length_text = self.headers.get("Content-Length")
        if length_text is None:
            raise HttpError(411, "Content-Length header required")
        try:
            length = int(length_text)
        except ValueError:
            raise HttpError(400, f"Content-Length {length_text!r} is not an integer") from None
        if length < 0:
            raise HttpError(400, "negative Content-Length")
        limit = self.server.node.max_body_bytes
        if length > limit:
            self._drain(length)
            raise HttpError(413, f"request body of {length} bytes exceeds the node's limit of {limit} bytes")
        raw = self.rfile.read(length)
        if len(raw) != length:
            raise HttpError(400, f"request body truncated: {len(raw)} of {length} bytes")
        if not raw:
            return {}
        try:
            return json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise HttpError(400, f"request body is not valid JSON: {exc}") from None
        except RecursionError:
            raise HttpError(400, "request body is nested too deeply") from None

    def _drain(self, length: int) -> None:
        """Read and drop a refused body (up to a cap) so the client can read our 413 instead of
        a connection reset; bodies beyond the cap are cut off by closing the connection."""
        left = min(length, 4 * self.server.node.max_body_bytes)
        while left > 0:
            chunk = self.rfile.read(min(left, 1 << 20))
            if not chunk:
                break
            left -= len(chunk)

    def _dispatch(self, method: str) -> None:
        node = self.server.node
        token = self.headers.get(LEASE_HEADER) or None
        path = self.path.split("?", 1)[0].rstrip("/") or "/"
        routes = {("GET", "/alive"), ("POST", "/reset"), ("POST", "/infer"), ("POST", "/release")}
        try:
            if (method, path) not in routes:
                if any(p == path for _, p in routes):
                    raise HttpError(405, f"{method} not allowed on {path}")
                raise HttpError(404, f"no endpoint {path}: use GET /alive, POST /reset, POST /infer")
            if method == "GET":
                self._send(200, node.alive())
                return
            body = self._read_json()
            if path == "/reset":
                self._send(200, node.reset(token))
            elif path == "/infer":
                try:
                    self._send(200, node.infer(body, token))
                except WireError as exc:
                    raise HttpError(400, f"bad /infer request: {exc}") from None
            else:
                self._send(200, node.release(token))
        except HttpError as exc:
            # A body we refused to read must not be parsed as the next request: close.
            self._send(exc.status, {"error": exc.message}, close=exc.status in (400, 411, 413))
        except (BrokenPipeError, ConnectionResetError):
            raise
        except Exception as exc:  # a bug of ours must not take the node down
            traceback.print_exc(file=sys.stderr)
            self._send(500, {"error": f"node error: {type(exc).__name__}: {exc}"}, close=True)

    def _handle(self, method: str) -> None:
        try:
            self._dispatch(method)
        except (BrokenPipeError, ConnectionResetError):
            # The client gave up (e.g. its timeout) before our answer: nothing to tell it.
            self.close_connection = True

    def do_GET(self) -> None:  # noqa: N802 - stdlib naming
        self._handle("GET")

    def do_POST(self) -> None:  # noqa: N802
        self._handle("POST")

    def do_PUT(self) -> None:  # noqa: N802
        self._handle("PUT")

    def do_DELETE(self) -> None:  # noqa: N802
        self._handle("DELETE")


class _NodeServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], node: ModelNode, verbose: bool) -> None:
        super().__init__(address, _Handler)
        self.node = node
        self.verbose = verbose


class NodeServer:
    """A running node: `url`, `serve_forever()` or `start()` in a background thread, `close()`."""

    def __init__(self, planner: Planner, host: str = "127.0.0.1", port: int = 0,
                 lease_ttl_s: float = DEFAULT_LEASE_TTL_S, max_body_bytes: int = DEFAULT_MAX_BODY_BYTES,
                 verbose: bool = False) -> None:
        self.node = ModelNode(planner, lease_ttl_s=lease_ttl_s, max_body_bytes=max_body_bytes)
        self._server = _NodeServer((host, port), self.node, verbose)
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        host, port = self._server.server_address[:2]
        return f"http://{host}:{port}"

    def serve_forever(self) -> None:
        self._server.serve_forever(poll_interval=0.2)

    def start(self) -> NodeServer:
        self._thread = threading.Thread(target=self.serve_forever, name="bridgead-node", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._server.shutdown()
        self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)

    def __enter__(self) -> NodeServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
