"""The NeuroNCAP-compatible HTTP model node (`bridgead.serve`) and the `http` planner.

The node runs on loopback in a thread; a small deterministic planner stands behind it
so that the wire format can be checked field by field (what reaches the planner, what
comes back), without the model.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import socket
import threading
import time
import urllib.error
import urllib.request

import numpy as np
import pytest
import torch

from bridgead.interface import CAMERA_NAMES, Command, EgoState, Observation, Plan, PlanAux
from bridgead.serve import LEASE_HEADER, NodeServer
from bridgead.wire import (
    WireError,
    decode_image,
    encode_image,
    observation_to_request,
    plan_to_response,
    request_to_observation,
    response_to_plan,
)
from campaigns.planners.http import HttpPlanner, NodeError


def make_observation(seed: int = 0, size=(40, 24), t: float = 1.5) -> Observation:
    rng = np.random.default_rng(seed)
    w, h = size
    images = {cam: rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for cam in CAMERA_NAMES}
    k = np.array([[30.0, 0, w / 2], [0, 30.0, h / 2], [0, 0, 1]])
    calib = {}
    for i, cam in enumerate(CAMERA_NAMES):
        cam2ego = np.eye(4)
        cam2ego[:3, 3] = [1.0 + 0.1 * i, 0.0, 1.6]
        calib[cam] = (k + i * 1e-3, cam2ego)
    canbus = rng.normal(size=16)
    canbus[13:16] = [11.5, 0.25, 0.0]
    ego2world = np.eye(4)
    ego2world[:2, 3] = rng.normal(size=2) * 10
    return Observation(
        timestamp=t, images=images, calibration=calib, ego2world=ego2world,
        ego_state=EgoState(speed=float(np.hypot(11.5, 0.25)), velocity=np.array([11.5, 0.25]),
                           acceleration=canbus[7:9].copy(), yaw_rate=float(canbus[12]), canbus=canbus),
        route=np.stack([np.linspace(0, 100, 11), np.zeros(11)], axis=1),
        command=Command.LEFT,
    )


class EchoPlanner:
    """A plan that is a function of everything the node passed on, plus a full aux."""

    name = "echo"
    privileged = False

    def __init__(self, delay_s: float = 0.0, fail: bool = False) -> None:
        self.delay_s, self.fail = delay_s, fail
        self.seen: list[Observation] = []
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1
        self.seen.clear()

    def plan(self, observation: Observation) -> Plan:
        if self.fail:
            raise RuntimeError("model exploded")
        time.sleep(self.delay_s)
        self.seen.append(observation)
        mean = float(np.mean(observation.images["CAM_FRONT"])) / 255.0
        traj = np.stack([np.arange(1, 7) * 0.5 * observation.ego_state.speed,
                         np.full(6, mean + observation.command.neuroncap_index)], axis=1)
        aux = PlanAux(
            boxes=np.array([[10.0, 1.0, 0.8, 4.5, 1.9, 1.6, 0.1], [20.0, -3.0, 0.9, 0.6, 0.6, 1.8, 1.5]]),
            box_scores=np.array([0.9, 0.6]), box_classes=["car", "pedestrian"], track_ids=np.array([7, 9]),
            motion=np.zeros((2, 3, 12, 2)) + 1.25, motion_scores=np.full((2, 3), 1 / 3),
            plan_modes=np.stack([traj, traj * 0.5]), plan_scores=np.array([0.7, 0.3]), chosen_mode=0,
            map_polylines=[np.array([[0.0, 1.75], [50.0, 1.75]])], map_classes=["lane_divider"],
            map_scores=np.array([0.8]))
        return Plan(trajectory=traj, aux=aux)


@pytest.fixture
def node():
    planner = EchoPlanner()
    with NodeServer(planner, lease_ttl_s=30) as server:
        yield server, planner


def post(url: str, body: bytes, headers: dict | None = None, method: str = "POST"):
    request = urllib.request.Request(url, data=body, method=method,
                                     headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(request, timeout=20) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as exc:
        return exc.code, json.loads(exc.read())


def alive(url: str) -> int:
    with urllib.request.urlopen(url + "/alive", timeout=5) as response:
        return response.status


# ----------------------------------------------------------------------------- wire format

def test_images_round_trip_as_torch_saved_uint8_tensors():
    image = np.random.default_rng(1).integers(0, 256, (7, 5, 3), dtype=np.uint8)
    text = encode_image(image)
    raw = base64.b64decode(text)
    assert torch.equal(torch.load(io.BytesIO(raw), weights_only=True), torch.from_numpy(image))
    assert np.array_equal(decode_image(text, "CAM_FRONT"), image)


def test_request_uses_neuroncap_field_names_and_encodings():
    obs = make_observation()
    body = observation_to_request(obs)
    assert set(body) == {"images", "ego2world", "timestamp", "canbus", "command", "calibration", "route"}
    assert body["timestamp"] == 1_500_000 and isinstance(body["timestamp"], int)
    assert body["command"] == 1                      # LEFT; RIGHT 0, STRAIGHT 2
    assert len(body["canbus"]) == 16
    assert set(body["calibration"]) == {"camera2image", "camera2ego", "lidar2ego"}
    assert np.array_equal(body["calibration"]["camera2image"]["CAM_BACK"], obs.calibration["CAM_BACK"][0])
    back = request_to_observation(json.loads(json.dumps(body)))
    for cam in CAMERA_NAMES:
        assert np.array_equal(back.images[cam], obs.images[cam])
        assert np.array_equal(back.calibration[cam][1], obs.calibration[cam][1])
    assert np.array_equal(back.ego2world, obs.ego2world)
    assert np.array_equal(back.ego_state.canbus, obs.ego_state.canbus)
    assert back.ego_state.speed == pytest.approx(obs.ego_state.speed)
    assert back.ego_state.yaw_rate == obs.ego_state.canbus[12]
    assert back.command is Command.LEFT and back.timestamp == pytest.approx(1.5)
    assert np.array_equal(back.route, obs.route)


def test_a_plain_neuroncap_answer_becomes_a_plan():
    # what a NeuroNCAP model node answers: only NeuroNCAP's keys, boxes without height
    body = {"trajectory": [[1.0 * k, 0.0] for k in range(1, 7)],
            "aux_outputs": {"objects_in_bev": [[12.0, -1.0, 4.4, 1.8, 0.2]], "object_classes": ["car"],
                            "object_scores": [0.7], "object_ids": [3],
                            "future_trajs": np.zeros((1, 2, 6, 2)).tolist()}}
    plan = response_to_plan(body)
    assert plan.trajectory.shape == (6, 2)
    np.testing.assert_allclose(plan.aux.boxes, [[12.0, -1.0, 0.8, 4.4, 1.8, 1.6, 0.2]])
    assert plan.aux.track_ids.tolist() == [3] and plan.aux.motion.shape == (1, 2, 6, 2)
    assert plan.aux.plan_modes is None
    assert response_to_plan({"trajectory": body["trajectory"], "aux_outputs": {}}).aux is None
    with pytest.raises(WireError, match="shape"):
        response_to_plan({"trajectory": [[0.0, 0.0]] * 4, "aux_outputs": {}})
    with pytest.raises(WireError, match="future_trajs"):
        response_to_plan(dict(body, aux_outputs=dict(body["aux_outputs"], future_trajs=[[1.0, 2.0]])))


# ----------------------------------------------------------------------------- node + planner

def test_planner_through_node_matches_in_process(node):
    server, behind = node
    obs = make_observation(seed=3)
    reference = EchoPlanner().plan(obs)
    client = HttpPlanner([server.url], timeout_s=10)
    client.reset()
    assert behind.resets == 1
    plan = client.plan(obs)
    np.testing.assert_array_equal(plan.trajectory, reference.trajectory)
    aux, ref = plan.aux, reference.aux
    np.testing.assert_array_equal(aux.boxes, ref.boxes)
    assert aux.box_classes == ref.box_classes
    np.testing.assert_array_equal(aux.track_ids, ref.track_ids)
    np.testing.assert_array_equal(aux.motion, ref.motion)
    np.testing.assert_array_equal(aux.plan_modes, ref.plan_modes)
    np.testing.assert_array_equal(aux.plan_scores, ref.plan_scores)
    assert aux.chosen_mode == 0 and aux.map_classes == ["lane_divider"]
    # what reached the planner behind the node is the observation (less ground truth)
    seen = behind.seen[-1]
    assert np.array_equal(seen.images["CAM_BACK_LEFT"], obs.images["CAM_BACK_LEFT"])
    assert seen.command is Command.LEFT
    client.close()


def test_neuroncap_response_fields(node):
    server, _ = node
    body = json.dumps(observation_to_request(make_observation())).encode()
    status, body = post(server.url + "/infer", body)
    assert status == 200
    assert np.asarray(body["trajectory"]).shape == (6, 2)
    aux = body["aux_outputs"]
    assert np.asarray(aux["objects_in_bev"]).shape == (2, 5)        # x, y, l, w, yaw
    assert aux["objects_in_bev"][0] == [10.0, 1.0, 4.5, 1.9, 0.1]
    assert aux["object_classes"] == ["car", "pedestrian"]
    assert aux["object_ids"] == [7, 9] and len(aux["object_scores"]) == 2
    assert np.asarray(aux["future_trajs"]).shape == (2, 3, 12, 2)


# NeuroNCAP's client (neuro_ncap/components/model_api.py, ModelAuxOutput.from_json): a field
# that is missing or null reads as empty; otherwise torch.tensor(value) must have the expected
# number of dimensions and the expected size wherever that size is fixed (0 = any).
NEURONCAP_AUX_SHAPES = {"objects_in_bev": (0, 5), "object_scores": (0,), "object_ids": (0,),
                        "future_trajs": (0, 0, 0, 2)}


def neuroncap_client_reads(response: dict) -> dict[str, torch.Tensor]:
    aux = response["aux_outputs"]          # the client indexes the key: it must be there
    parsed = {}
    for key, shape in NEURONCAP_AUX_SHAPES.items():
        if aux.get(key) is None:
            parsed[key] = torch.empty(shape)
            continue
        value = torch.tensor(aux[key])
        assert value.dim() == len(shape), f"{key}: {tuple(value.shape)} for expected {shape}"
        fixed = [(a, b) for a, b in zip(value.shape, shape, strict=True) if b]
        assert all(a == b for a, b in fixed), f"{key}: {tuple(value.shape)}"
        parsed[key] = value
    classes = aux.get("object_classes", []) or []
    assert len(classes) == len(parsed["objects_in_bev"])
    return parsed


def _aux_with(n: int, motion: bool) -> PlanAux:
    rng = np.random.default_rng(n)
    return PlanAux(boxes=rng.normal(size=(n, 7)), box_scores=rng.uniform(size=n), box_classes=["car"] * n,
                   track_ids=np.arange(n), motion=rng.normal(size=(n, 3, 12, 2)) if motion else None,
                   motion_scores=np.full((n, 3), 1 / 3) if motion else None)


@pytest.mark.parametrize("aux", [None, _aux_with(0, True), _aux_with(0, False), _aux_with(1, False),
                                 _aux_with(3, True)], ids=["no-aux", "0-boxes", "0-boxes-no-motion",
                                                           "1-box", "3-boxes"])
def test_every_response_field_parses_in_neuroncaps_client(aux):
    plan = Plan(trajectory=np.cumsum(np.ones((6, 2)), axis=0), aux=aux)
    response = json.loads(json.dumps(plan_to_response(plan)))
    parsed = neuroncap_client_reads(response)
    n = 0 if aux is None else len(aux.boxes)
    assert parsed["objects_in_bev"].shape[0] == parsed["object_scores"].shape[0] == n
    assert parsed["object_ids"].shape[0] == n
    if aux is not None and aux.motion is not None and n:
        assert tuple(parsed["future_trajs"].shape) == (n, 3, 12, 2)
    back = response_to_plan(response)          # and the testbed's own client reads it back
    assert (0 if back.aux is None or back.aux.boxes is None else len(back.aux.boxes)) == n


def test_reset_clears_the_planner_state(node):
    server, behind = node
    client = HttpPlanner([server.url])
    client.reset()
    client.plan(make_observation())
    assert len(behind.seen) == 1
    client.reset()
    assert behind.seen == [] and behind.resets == 2


# ----------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("body, status, words", [
    (b"{not json", 400, "not valid JSON"),
    (b"[1, 2]", 400, "JSON object"),
    (json.dumps({"images": {}}).encode(), 400, "ego2world"),
    (b"[" * 100_000 + b"]" * 100_000, 400, "nested too deeply"),
    (b"\xff\xfe not utf-8", 400, "not valid JSON"),
])
def test_malformed_requests_get_4xx_and_node_keeps_serving(node, body, status, words):
    server, _ = node
    code, answer = post(server.url + "/infer", body)
    assert code == status and words in answer["error"]
    assert alive(server.url) == 200


def test_bad_fields_are_named(node):
    server, _ = node
    base = observation_to_request(make_observation())
    cases = {
        "command": (dict(base, command=5), "command"),
        "canbus": (dict(base, canbus=[0.0] * 3), "canbus"),
        "ego2world": (dict(base, ego2world=[[1.0, 0.0], [0.0, 1.0]]), "ego2world"),
        "image": (dict(base, images=dict(base["images"], CAM_FRONT="@@not-base64@@")), "images.CAM_FRONT"),
    }
    for name, (body, words) in cases.items():
        code, answer = post(server.url + "/infer", json.dumps(body).encode())
        assert code == 400 and words in answer["error"], (name, answer)


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")   # torch notes the foreign pickle
def test_pickled_objects_are_refused_not_unpickled(node):
    server, _ = node

    class Evil:
        def __reduce__(self):
            return (print, ("unpickled!",))

    base = observation_to_request(make_observation())
    evil = base64.b64encode(pickle.dumps(Evil())).decode()
    code, answer = post(server.url + "/infer",
                        json.dumps(dict(base, images=dict(base["images"], CAM_FRONT=evil))).encode())
    assert code == 400 and "weights_only" in answer["error"]
    # a tensor of the wrong dtype is refused too
    buffer = io.BytesIO()
    torch.save(torch.zeros(4, 4, 3), buffer)
    floaty = base64.b64encode(buffer.getvalue()).decode()
    code, answer = post(server.url + "/infer",
                        json.dumps(dict(base, images=dict(base["images"], CAM_FRONT=floaty))).encode())
    assert code == 400 and "uint8" in answer["error"]


def test_oversized_request_gets_413():
    with NodeServer(EchoPlanner(), max_body_bytes=10_000) as server:
        code, answer = post(server.url + "/infer", b" " * 50_000)
        assert code == 413 and "exceeds" in answer["error"]
        assert alive(server.url) == 200


def test_unknown_endpoint_and_method(node):
    server, _ = node
    assert post(server.url + "/fly", b"{}")[0] == 404
    assert post(server.url + "/infer", None, method="GET")[0] == 405


def test_missing_content_length_gets_411(node):
    server, _ = node
    host, port = server.url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=5) as sock:
        sock.sendall(b"POST /infer HTTP/1.1\r\nHost: x\r\n\r\n")
        assert b" 411 " in sock.recv(4096).split(b"\r\n")[0] + b" "
    assert alive(server.url) == 200


def test_planner_failure_is_a_500_with_message_and_a_run_error():
    with NodeServer(EchoPlanner(fail=True)) as server:
        client = HttpPlanner([server.url])
        client.reset()
        with pytest.raises(NodeError, match="model exploded"):
            client.plan(make_observation())
        assert alive(server.url) == 200


# ----------------------------------------------------------------------------- failures of the link

def test_unreachable_node_is_a_clear_error_not_a_hang():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    client = HttpPlanner([f"http://127.0.0.1:{port}"], timeout_s=2)
    start = time.monotonic()
    with pytest.raises(NodeError, match="unreachable"):
        client.reset()
    assert time.monotonic() - start < 5


def test_slow_node_times_out_with_message():
    with NodeServer(EchoPlanner(delay_s=3.0)) as server:
        client = HttpPlanner([server.url], timeout_s=0.5)
        client.reset()
        start = time.monotonic()
        with pytest.raises(NodeError, match=r"did not answer /infer within 0.5 s"):
            client.plan(make_observation())
        assert time.monotonic() - start < 2.5


def test_bad_spec_is_rejected():
    with pytest.raises(ValueError, match="http://"):
        HttpPlanner(["ftp://x"])
    with pytest.raises(ValueError):
        HttpPlanner.from_spec({"name": "http", "urls": ["http://a:1"], "timout_s": 3})


# ----------------------------------------------------------------------------- leases

def test_a_leased_node_refuses_a_second_run_until_released(node):
    server, _ = node
    first = HttpPlanner([server.url], token="first")
    second = HttpPlanner([server.url], lease_wait_s=0.0, token="second")
    first.reset()
    with pytest.raises(NodeError, match="busy"):
        second.reset()
    # the raw protocol says 409
    code, answer = post(server.url + "/reset", b"{}", headers={LEASE_HEADER: "someone-else"})
    assert code == 409 and "busy" in answer["error"]
    # a client without a token (NeuroNCAP's own) is refused too while the run lasts
    infer = json.dumps(observation_to_request(make_observation())).encode()
    assert post(server.url + "/infer", infer)[0] == 409
    first.close()
    second.reset()
    assert second.url == server.url


def test_waiting_worker_gets_the_node_when_it_frees(node):
    server, _ = node
    first = HttpPlanner([server.url], token="a")
    second = HttpPlanner([server.url], lease_wait_s=10, token="b")
    first.reset()
    threading.Timer(0.5, first.close).start()
    start = time.monotonic()
    second.reset()
    assert 0.3 < time.monotonic() - start < 5


def test_lease_lapses_when_holder_goes_quiet():
    with NodeServer(EchoPlanner(), lease_ttl_s=0.3) as server:
        HttpPlanner([server.url], token="dead").reset()     # never released: a worker that died
        late = HttpPlanner([server.url], lease_wait_s=3, token="late")
        late.reset()
        assert late.url == server.url


def test_planners_of_one_process_share_its_lease(node):
    # the runner builds a new planner for every run of a worker: the next run's planner
    # must find the node still its own, not wait for the previous one's lease to lapse
    server, _ = node
    HttpPlanner([server.url], lease_wait_s=0.0).reset()
    nxt = HttpPlanner([server.url], lease_wait_s=0.0)
    nxt.reset()
    assert nxt.url == server.url
    nxt.close()
    assert not server.node.leased


def test_workers_spread_over_nodes():
    with NodeServer(EchoPlanner()) as a, NodeServer(EchoPlanner()) as b:
        urls = [a.url, b.url]
        planners = [HttpPlanner(urls, lease_wait_s=0.0, token=f"worker{i}") for i in range(2)]
        for p in planners:
            p.reset()
        assert {p.url for p in planners} == set(urls)
        with pytest.raises(NodeError, match="busy"):
            HttpPlanner(urls, lease_wait_s=0.0, token="third").reset()
        # a worker keeps its node for its next run
        kept = planners[0].url
        planners[0].reset()
        assert planners[0].url == kept


def test_a_waiting_worker_is_not_starved_by_a_busy_one(node):
    server, _ = node
    busy = HttpPlanner([server.url], lease_wait_s=10, token="busy")
    waiting = HttpPlanner([server.url], lease_wait_s=10, token="waiting")
    busy.reset()
    waiter = threading.Thread(target=waiting.reset)
    waiter.start()
    time.sleep(0.6)                       # the waiting worker has been refused at least once
    again = threading.Thread(target=busy.reset)   # the busy worker's next run: it must hand over
    again.start()
    waiter.join(timeout=5)
    assert not waiter.is_alive() and waiting.url == server.url
    waiting.end_run()                     # the runner's end of run frees the node at once
    again.join(timeout=5)
    assert not again.is_alive() and busy.url == server.url


# ----------------------------------------------------------------------------- a campaign through a node

HTTP_CAMPAIGN = """
name: http-node
seed: 5
runs_per_scenario: 2
duration_s: 2.5
planner: {planner}
controller: {{name: mpc}}
render: {{width: 96, height: 48}}
scenarios:
  - id: parked
    type: stationary
    world: straight
    ego: {{speed_mps: 11}}
    actors:
      - kind: car
        target: true
        waypoints: [[0.0, 28.0, 0.0]]
        jitter: {{s_m: 3.0, l_m: 0.3}}
"""

MACHINE_FIGURES = {"wall_s", "ref_wall_s", "finished_at", "planner_ms_mean", "planner_ms_max",
                   "controller_ms_mean", "controller_ms_max", "render_ms_mean", "planner"}


def _campaign_rows(tmp_path, planner_yaml: str, name: str, workers: int = 0, runs: int = 2,
                   keep_timing: bool = False) -> dict:
    from campaigns.executors import run_local
    from campaigns.jobs import plan_jobs
    from campaigns.runner import RunOptions
    from campaigns.schema import load_campaign
    from campaigns.store import ResultsStore, read_rows
    path = tmp_path / f"{name}.yaml"
    path.write_text(HTTP_CAMPAIGN.format(planner=planner_yaml).replace("runs_per_scenario: 2",
                                                                       f"runs_per_scenario: {runs}"))
    campaign = load_campaign(path)
    with ResultsStore(tmp_path / name) as store:
        run_local(plan_jobs(campaign), campaign, RunOptions(), store, workers=workers)
    drop = set() if keep_timing else MACHINE_FIGURES
    return {(r["scenario_id"], r["run_index"]): {k: v for k, v in r.items() if k not in drop}
            for r in read_rows(tmp_path / name)}


@pytest.mark.parametrize("served", ["constant_velocity", "no_action"])
def test_campaign_through_a_node_matches_the_in_process_planner(tmp_path, served):
    from campaigns.planners import build_planner
    with NodeServer(build_planner({"name": served})) as server:
        remote = _campaign_rows(tmp_path, f"{{name: http, urls: ['{server.url}'], timeout_s: 20}}", "remote")
        assert server.node.requests_served >= 4      # every plan of both runs went over the wire
    local = _campaign_rows(tmp_path, f"{{name: {served}}}", "local")
    assert set(remote) == set(local) and len(local) == 2
    for key, row in local.items():
        assert row["status"] == "ok", row["error"]
        assert remote[key] == row, key


def test_two_worker_processes_share_one_node_without_waiting_for_lapses(tmp_path):
    # More workers than nodes: each run leases the node and frees it when it ends (the
    # run's planner object is dropped), so no run waits for a lease to lapse (60 s here).
    from campaigns.planners import build_planner
    with NodeServer(build_planner({"name": "constant_velocity"}), lease_ttl_s=60) as server:
        remote = _campaign_rows(tmp_path, f"{{name: http, urls: ['{server.url}']}}", "two", workers=2, runs=4,
                                keep_timing=True)
    local = _campaign_rows(tmp_path, "{name: constant_velocity}", "one", runs=4)
    assert len(remote) == 4
    for key, row in remote.items():
        assert row["status"] == "ok", row["error"]
        assert row["wall_s"] < 40.0, (key, row["wall_s"])
        assert {k: v for k, v in row.items() if k not in MACHINE_FIGURES} == local[key]


def test_campaign_with_an_unreachable_node_records_clear_run_errors(tmp_path):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    start = time.monotonic()
    spec = f"{{name: http, urls: ['http://127.0.0.1:{port}'], timeout_s: 2}}"
    rows = _campaign_rows(tmp_path, spec, "dead")
    assert time.monotonic() - start < 60
    for row in rows.values():
        assert row["status"] == "error" and "unreachable" in row["error"] and str(port) in row["error"]


def test_serve_command_starts_a_node_and_rejects_bad_options():
    import subprocess
    import sys
    proc = subprocess.Popen([sys.executable, "-m", "campaigns.cli", "serve", "--planner", "constant_velocity",
                             "--port", "0"], stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()     # "bridgead serve: constant_velocity on http://127.0.0.1:PORT ..."
        url = line.split(" on ", 1)[1].split()[0]
        assert alive(url) == 200
        client = HttpPlanner([url])
        client.reset()
        from campaigns.planners.simple import ConstantVelocityPlanner
        obs = make_observation()
        expected = ConstantVelocityPlanner().plan(obs).trajectory
        np.testing.assert_array_equal(client.plan(obs).trajectory, expected)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    bad = subprocess.run([sys.executable, "-m", "campaigns.cli", "serve", "--port", "70000"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "70000" in bad.stderr


def test_bridgead_through_a_node_drives_exactly_like_in_process(tmp_path):
    """The model behind `bridgead serve` (untrained weights, same seed) on the same run:
    the driven trajectory is bit for bit the in-process one, with the rescore layer
    reading the aux that came over the wire."""
    from bridgead.adapter import BridgeADPlanner
    from campaigns.runner import draw_jitter, simulate
    from campaigns.safety import build_safety
    from campaigns.schema import load_campaign
    path = tmp_path / "c.yaml"
    path.write_text(HTTP_CAMPAIGN.format(planner="{name: bridgead}"))
    campaign = load_campaign(path)
    scenario = campaign.scenarios[0]
    draw = draw_jitter(scenario, 1, 0)
    torch.set_num_threads(1)
    local = simulate(campaign, scenario, draw, BridgeADPlanner(allow_random_init=True), float("inf"),
                     safety=build_safety({"name": "rescore"}))
    with NodeServer(BridgeADPlanner(allow_random_init=True)) as server:
        remote = simulate(campaign, scenario, draw, HttpPlanner([server.url]), float("inf"),
                          safety=build_safety({"name": "rescore"}))
    assert np.array(local.ego_xy).shape == np.array(remote.ego_xy).shape
    np.testing.assert_array_equal(np.array(local.ego_xy), np.array(remote.ego_xy))
    assert local.collided == remote.collided
