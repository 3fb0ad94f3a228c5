"""The `http` planner: drives runs through NeuroNCAP-compatible model nodes.

Campaign file: `planner: {name: http, urls: [http://host:port, ...], timeout_s: 30,
lease_wait_s: 300}`. Any NeuroNCAP model node (or `bridgead serve`) can be evaluated.

A node holds one run's memory, so a run leases one node for its whole duration: at
`reset()` the planner posts `/reset` with its lease token (header `X-BridgeAD-Lease`)
to the first free node, trying the URLs in turn from a per-process offset; a node
leased by another worker answers 409 and the next URL is tried, waiting (up to
`lease_wait_s`) while all are busy. The lease lives in the node (see
`bridgead.serve`), so it works across processes and machines (local workers and Ray
alike). The lease belongs to the process (a worker keeps its planner across runs,
campaigns.runner.worker_planner); it ends with `end_run()` / `close()` (the runner calls
`end_run()` after every run), when the planner object is dropped (a finalizer posts
`/release`), at interpreter exit, or
lapses when the holder goes quiet (a worker that died). A planner that starts a run
while its process still holds a node tries that node first, but hands it over when the
node reports another worker waiting for it, so no worker starves when there are more
workers than nodes.

Timeouts, unreachable nodes and bad answers raise `NodeError` with the URL and the
cause: the runner records them as run errors; nothing waits forever.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import urllib.error
import urllib.request
import uuid
import weakref
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

from bridgead.interface import Observation, Plan
from bridgead.serve import LEASE_HEADER
from bridgead.wire import WireError, observation_to_request, response_to_plan

BUSY_POLL_S = 0.25
HANDOFF_S = 3 * BUSY_POLL_S   # after releasing to a waiting worker: long enough for its next poll


class NodeError(RuntimeError):
    """A model node that cannot serve a run: unreachable, too slow, busy for too long, or a bad answer."""


class HttpPlannerSpec(BaseModel):
    """The campaign file's `planner:` block for `http` (validated at the boundary)."""

    model_config = ConfigDict(extra="forbid")
    name: Literal["http"] = "http"
    urls: list[str] = Field(min_length=1)
    timeout_s: float = Field(default=30.0, gt=0, description="per request, s")
    lease_wait_s: float = Field(default=300.0, ge=0,
                                description="how long to wait while every node is busy, s")
    send_route: bool = True

    @field_validator("urls")
    @classmethod
    def _http_urls(cls, urls: list[str]) -> list[str]:
        for url in urls:
            if not url.startswith(("http://", "https://")):
                raise ValueError(f"node URL {url!r} must start with http:// or https://")
        if len(set(urls)) != len(urls):
            raise ValueError("node URLs repeat")
        return [u.rstrip("/") for u in urls]


class _Lease:
    """A lease holder: its token, the node it holds (None: none) and which planner object
    acquired it (`id`)."""

    def __init__(self, token: str | None = None) -> None:
        self.pid = os.getpid()
        self.token = token or uuid.uuid4().hex
        self.url: str | None = None
        self.holder: int | None = None


_PROCESS_LEASE: _Lease | None = None


def _post_release(url: str, token: str, timeout_s: float) -> bool:
    """POST /release; returns whether the node says another client is waiting (False on
    any failure: the lease then lapses on its own)."""
    request = urllib.request.Request(url + "/release", data=b"{}", method="POST", headers={
        "Content-Type": "application/json", LEASE_HEADER: token})
    try:
        with urllib.request.urlopen(request, timeout=timeout_s) as response:
            return bool(json.loads(response.read() or b"{}").get("waiting"))
    except (OSError, ValueError, urllib.error.URLError):
        return False


def _release_if_holder(lease: _Lease, holder: int, timeout_s: float) -> None:
    """Finalizer of a planner object: the runner builds one planner per run and drops it
    when the run ends, so this frees the node right after the run, for other workers."""
    if lease.url is not None and lease.holder == holder and lease.pid == os.getpid():
        url, lease.url, lease.holder = lease.url, None, None
        _post_release(url, lease.token, timeout_s)


def _process_lease() -> _Lease:
    """The lease of this process. A process runs one run at a time and the runner builds a
    new planner for every run, so the token and the held node belong to the process (a
    forked child gets its own)."""
    global _PROCESS_LEASE
    if _PROCESS_LEASE is None or _PROCESS_LEASE.pid != os.getpid():
        _PROCESS_LEASE = _Lease()
    return _PROCESS_LEASE


class HttpPlanner:
    """Planner over HTTP model nodes; one leased node per run.

    token: None shares this process's lease (what campaigns use); a string gives the
    planner a lease of its own (several clients in one process, e.g. tests)."""

    privileged = False

    def __init__(self, urls: list[str], timeout_s: float = 30.0, lease_wait_s: float = 300.0,
                 send_route: bool = True, token: str | None = None) -> None:
        spec = HttpPlannerSpec(urls=urls, timeout_s=timeout_s, lease_wait_s=lease_wait_s,
                               send_route=send_route)
        self.name = "http"
        self.urls = spec.urls
        self.timeout_s = spec.timeout_s
        self.lease_wait_s = spec.lease_wait_s
        self.send_route = spec.send_route
        self._own = _Lease(token) if token is not None else None
        # Released when this object is dropped (the end of its run) or at interpreter exit.
        weakref.finalize(self, _release_if_holder, self._lease, id(self), min(self.timeout_s, 5.0))

    @property
    def _lease(self) -> _Lease:
        return self._own if self._own is not None else _process_lease()

    @property
    def token(self) -> str:
        return self._lease.token

    @property
    def url(self) -> str | None:
        """The node this planner's lease holds now."""
        return self._lease.url

    @url.setter
    def url(self, value: str | None) -> None:
        self._lease.url = value

    @classmethod
    def from_spec(cls, spec: dict[str, Any]) -> HttpPlanner:
        parsed = HttpPlannerSpec.model_validate(spec)
        return cls(parsed.urls, parsed.timeout_s, parsed.lease_wait_s, parsed.send_route)

    # ------------------------------------------------------------------ HTTP
    def _post(self, url: str, endpoint: str, body: dict[str, Any]) -> tuple[int, Any]:
        """POST JSON; returns (status, decoded body). NodeError for transport failures."""
        data = json.dumps(body).encode("utf-8")
        request = urllib.request.Request(url + endpoint, data=data, method="POST", headers={
            "Content-Type": "application/json", LEASE_HEADER: self.token})
        try:
            with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                return response.status, _decode(response.read(), url, endpoint)
        except urllib.error.HTTPError as exc:
            payload = exc.read()
            try:
                message = json.loads(payload).get("error", payload.decode("utf-8", "replace"))
            except (ValueError, AttributeError):
                message = payload.decode("utf-8", "replace")[:500]
            return exc.code, {"error": message}
        except TimeoutError:
            raise NodeError(f"model node {url} did not answer {endpoint} within "
                            f"{self.timeout_s:g} s") from None
        except urllib.error.URLError as exc:
            if isinstance(exc.reason, TimeoutError):
                raise NodeError(f"model node {url} did not answer {endpoint} within "
                                f"{self.timeout_s:g} s") from None
            raise NodeError(f"model node {url} is unreachable ({exc.reason})") from None
        except (ConnectionError, OSError) as exc:
            raise NodeError(f"model node {url} failed during {endpoint}: "
                            f"{type(exc).__name__}: {exc}") from None

    # ------------------------------------------------------------------ lease
    def _acquire(self) -> str:
        """Reset (and so lease) the first free node; keep the current one when still ours."""
        order = list(self.urls)
        if self.url in order:    # our node first: a worker's runs stay on one node
            order.remove(self.url)
            order.insert(0, self.url)
        else:
            start = int(hashlib.sha256(self.token.encode()).hexdigest(), 16) % len(order)
            order = order[start:] + order[:start]
        deadline = time.monotonic() + self.lease_wait_s
        while True:
            unreachable: dict[str, str] = {}
            for url in order:
                try:
                    status, body = self._post(url, "/reset", {})
                except NodeError as exc:
                    unreachable[url] = str(exc)
                    continue
                if status == 200:
                    self._lease.holder = id(self)
                    return url
                if status != 409:
                    raise NodeError(f"model node {url} refused /reset with {status}: {body.get('error')}")
            if len(unreachable) == len(order):
                raise NodeError("no model node reachable: " + "; ".join(unreachable.values()))
            if time.monotonic() >= deadline:
                raise NodeError(f"every model node stayed busy for {self.lease_wait_s:g} s "
                                f"({', '.join(order)}); use more nodes or fewer workers")
            time.sleep(BUSY_POLL_S)

    def close(self) -> bool:
        """Release the leased node (also at interpreter exit); returns whether another
        client was waiting for it."""
        lease = self._lease
        url, lease.url, lease.holder = lease.url, None, None
        if url is None:
            return False
        return _post_release(url, lease.token, min(self.timeout_s, 5.0))

    def end_run(self) -> None:
        """After a run: frees the node for other workers while this one prepares its next run."""
        self.close()

    # ------------------------------------------------------------------ Planner
    def reset(self) -> None:
        if self.url is not None:
            # Still leased from the previous run (nobody called end_run): hand the node over
            # when another worker is waiting for it, so that no worker starves.
            last = self.url
            if self.close():
                time.sleep(HANDOFF_S)
            self.url = last   # try it first again (kept when nobody took it)
        self.url = self._acquire()

    def plan(self, observation: Observation) -> Plan:
        if self.url is None:
            self.reset()
        url = self.url
        body = observation_to_request(observation, send_route=self.send_route)
        status, answer = self._post(url, "/infer", body)
        if status != 200:
            raise NodeError(f"model node {url} answered /infer with {status}: {answer.get('error')}")
        try:
            return response_to_plan(answer)
        except WireError as exc:
            raise NodeError(f"model node {url}: {exc}") from None


def _decode(raw: bytes, url: str, endpoint: str) -> Any:
    try:
        return json.loads(raw) if raw else {}
    except (ValueError, UnicodeDecodeError):
        raise NodeError(f"model node {url} answered {endpoint} with non-JSON: {raw[:200]!r}") from None


def build(spec: dict[str, Any]) -> HttpPlanner:
    """What `campaigns.planners.build_planner` calls (its spec may lack `name`)."""
    return HttpPlanner.from_spec({"name": "http", **{k: v for k, v in spec.items() if k != "name"}})
