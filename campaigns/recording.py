"""`bridgead run ... --rerun`: one rerun recording (.rrd) per run, written headlessly.

`RerunRecorder(path)` is a `campaigns.hooks.RunHooks`: the runner calls it at the start,
at every plan (2 Hz), every tracker step (20 Hz) and at the end of a run. Nothing is
spawned or served: the recording is a `rr.RecordingStream` saved to a file, readable by
the viewer of the installed rerun-sdk (`rerun out/DIR/rerun/RUN.rrd`).

Everything is on the `sim_time` timeline (s of simulated time):

| entity | what |
| --- | --- |
| `cameras/CAM_*` | the six camera images, JPEG (quality 75), at the planner rate |
| `world/map/*`, `world/route` | the road map polylines and the ego route (static) |
| `world/ego` | the ego pose (transform) with its footprint box; `world/driven` the path so far |
| `world/actors` | ground-truth actor boxes (labelled by kind and id) |
| `world/detections` | the planner's detected boxes with track ids (from `Plan.aux`) |
| `world/motion` | the planner's predicted motion (most likely mode per agent) |
| `world/plan`, `world/plan_modes` | the planned trajectory, and all planning modes |
| `world/mpc` | the tracker's predicted trajectory |
| `scalars/*` | speed, steering and acceleration (request, measured), lateral error, solve ms, NNS |
| `events/log`, `world/collision` | the collision as a text event with its impact speed, and a point there |

The logging cost is bounded: images only at the planner rate, JPEG-compressed with
OpenCV (libjpeg-turbo, about 5x faster than PIL here); the 3D scene at the planner rate;
the tracker-rate signals (scalars, ego pose, the MPC's prediction) are buffered and sent
as columns once at the end of the run (one call per signal instead of one per step).
See docs/ecosystem.md for the measured overhead.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path
from typing import Any

import numpy as np

from bridgead.interface import CAMERA_NAMES

TIMELINE = "sim_time"
JPEG_QUALITY = 75
MAP_COLOURS = {"lane_divider": (200, 200, 200), "road_boundary": (255, 170, 0),
               "ped_crossing": (120, 200, 255)}
ACTOR_COLOUR, TARGET_COLOUR, DETECTION_COLOUR = (80, 160, 255), (255, 80, 80), (255, 220, 0)
PLAN_COLOUR, MPC_COLOUR = (0, 230, 120), (230, 0, 230)
DRIVEN_COLOUR, MOTION_COLOUR = (255, 255, 255), (255, 140, 0)


def recording_name(job: Any) -> str:
    """File name of a run's recording: `<scenario id>__<run index>.rrd` (id made file-safe)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(job.scenario_id))
    return f"{safe}__{int(job.run_index):03d}.rrd"


class RerunRecorderFactory:
    """`RunOptions.hooks_factory` for `--rerun`: one recorder per run under `out_dir/rerun/`.
    A class (not a lambda) so that it pickles into worker processes and Ray tasks."""

    def __init__(self, out_dir: str | Path, render_missing: bool = True) -> None:
        self.directory = Path(out_dir) / "rerun"
        self.render_missing = render_missing

    def __call__(self, job: Any) -> RerunRecorder:
        self.directory.mkdir(parents=True, exist_ok=True)
        return RerunRecorder(self.directory / recording_name(job), render_missing=self.render_missing)


def _ego_to_world(ego2world: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(..., 2) ego-frame points -> (..., 2) world xy."""
    m = np.asarray(ego2world, dtype=float)
    return np.asarray(xy, dtype=float) @ m[:2, :2].T + m[:2, 3]


def _z(xy: np.ndarray, z: float = 0.05) -> np.ndarray:
    """(..., 2) -> (..., 3) at height z (lines just above the road)."""
    xy = np.asarray(xy, dtype=float)
    return np.concatenate([xy, np.full(xy.shape[:-1] + (1,), z)], axis=-1)


def _yaw_quat(yaw: np.ndarray | float) -> np.ndarray:
    """Rotation about z as (..., 4) quaternions x, y, z, w (rerun's order)."""
    yaw = np.asarray(yaw, dtype=float)
    return np.stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)], axis=-1)


class RerunRecorder:
    """Run hooks that write one run's recording to `path` (see the module docstring)."""

    def __init__(self, path: str | Path, render_missing: bool = True,
                 jpeg_quality: int = JPEG_QUALITY) -> None:
        import rerun as rr
        self.rr = rr
        self.path = Path(path)
        self.render_missing = render_missing
        self.jpeg_quality = int(jpeg_quality)
        self.rec = None
        self.world = None
        self.driven: list[tuple[float, float]] = []
        self.series: dict[str, tuple[list[float], list[float]]] = {}   # scalar path -> (times, values)
        self.poses: tuple[list[float], list[list[float]], list[np.ndarray]] = ([], [], [])
        self.mpc: tuple[list[float], list[np.ndarray]] = ([], [])
        self.log_seconds = 0.0       # wall time spent logging, s (for the overhead figure)

    # ------------------------------------------------------------------ setup
    def _open(self, job: Any) -> None:
        rr = self.rr
        self.path.parent.mkdir(parents=True, exist_ok=True)
        run_id = self.path.stem if job is None else f"{job.scenario_id}/{job.run_index}"
        self.rec = rr.RecordingStream("bridgead_testbed", recording_id=run_id)
        # sim_time is the only timeline: a wall-clock one would make the viewer start on it.
        self.rec.set_log_time_enabled(False)
        self.rec.set_log_tick_enabled(False)
        self.rec.save(str(self.path), default_blueprint=default_blueprint())

    def _time(self, t: float) -> None:
        self.rec.set_time(TIMELINE, duration=float(t))

    # ------------------------------------------------------------------ hooks
    def on_start(self, world: Any, scenario: Any, job: Any) -> None:
        start = time.perf_counter()
        rr = self.rr
        self._open(job)
        self.world = world
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        wmap = world.map
        by_class: dict[str, list[np.ndarray]] = {}
        for line, cls in zip(wmap.polylines, wmap.classes, strict=True):
            by_class.setdefault(cls, []).append(_z(line, 0.02))
        for cls, lines in by_class.items():
            rec.log(f"world/map/{cls}", rr.LineStrips3D(lines, colors=MAP_COLOURS.get(cls, (180, 180, 180)),
                                                        radii=0.06), static=True)
        route = world.route
        s = np.arange(0.0, float(route.length), 2.0)
        route_xy = np.array([route.position(float(si), 0.0) for si in s])
        rec.log("world/route", rr.LineStrips3D([_z(route_xy, 0.03)], colors=(90, 90, 255), radii=0.04),
                static=True)
        length, width, height, ahead = ego_body(world)
        rec.log("world/ego/footprint", rr.Boxes3D(
            centers=[[ahead, 0.0, height / 2]], half_sizes=[[length / 2, width / 2, height / 2]],
            colors=(0, 200, 255), fill_mode="solid"), static=True)
        rec.log("events/log", rr.TextLog(
            f"scenario {getattr(scenario, 'id', '?')} ({getattr(scenario, 'type', '?')}) on "
            f"{getattr(scenario, 'world', '?')}, run {getattr(job, 'run_index', '?')}, "
            f"seed {getattr(job, 'seed', '?')}", level="INFO"), static=True)
        self._time(float(world.time))
        self._log_actors(world)
        self.log_seconds += time.perf_counter() - start

    def on_plan(self, t: float, observation: Any, plan: Any) -> None:
        start = time.perf_counter()
        rr, rec = self.rr, self.rec
        self._time(t)
        images = observation.images
        if not images and self.render_missing and self.world is not None:
            images = self.world.render()   # a planner that does not look still gets cameras in the log
        for cam in CAMERA_NAMES:
            if cam in images:
                jpeg = encode_jpeg(images[cam], self.jpeg_quality)
                rec.log(f"cameras/{cam}", rr.EncodedImage(contents=jpeg, media_type="image/jpeg"))
        e2w = np.asarray(observation.ego2world, dtype=float)
        traj = np.concatenate([e2w[:2, 3][None], _ego_to_world(e2w, plan.trajectory)], axis=0)
        rec.log("world/plan", rr.LineStrips3D([_z(traj, 0.15)], colors=PLAN_COLOUR, radii=0.12))
        self._log_aux(plan.aux, e2w)
        if self.world is not None:
            self._log_actors(self.world)
        if self.driven:
            rec.log("world/driven", rr.LineStrips3D([_z(np.array(self.driven), 0.08)], colors=DRIVEN_COLOUR,
                                                    radii=0.07))
        self._scalar("scalars/planner/command", t, float(observation.command.neuroncap_index))
        self.log_seconds += time.perf_counter() - start

    def _scalar(self, path: str, t: float, value: float) -> None:
        times, values = self.series.setdefault(path, ([], []))
        times.append(float(t))
        values.append(float(value))

    def on_control(self, t: float, state: Any, actuation: Any, reference: Any, tracker_info: Any) -> None:
        start = time.perf_counter()
        t = float(t)
        self.driven.append((float(state.x), float(state.y)))
        self.poses[0].append(t)
        self.poses[1].append([float(state.x), float(state.y), 0.0])
        self.poses[2].append(_yaw_quat(float(state.yaw)))
        self._scalar("scalars/speed_mps", t, state.speed)
        self._scalar("scalars/steering_rad/measured", t, state.steering)
        self._scalar("scalars/steering_rad/request", t, actuation.steering)
        self._scalar("scalars/acceleration_mps2/request", t, actuation.acceleration)
        self._scalar("scalars/acceleration_mps2/measured", t, state.ax)
        if reference is not None:
            self._scalar("scalars/lateral_error_m", t, lateral_error(reference.xy, state.x, state.y))
        if tracker_info is not None:
            self._scalar("scalars/solve_ms", t, tracker_info.solve_ms)
            pred = getattr(tracker_info, "predicted_xy", None)
            if pred is not None and len(pred):
                self.mpc[0].append(t)
                self.mpc[1].append(_z(np.asarray(pred, dtype=float), 0.2))
        self.log_seconds += time.perf_counter() - start

    def _send_buffers(self) -> None:
        """The tracker-rate signals, one column call per entity."""
        rr, rec = self.rr, self.rec
        for path, (times, values) in self.series.items():
            rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, duration=times)],
                             columns=rr.Scalars.columns(scalars=values))
        if self.poses[0]:
            rec.send_columns("world/ego", indexes=[rr.TimeColumn(TIMELINE, duration=self.poses[0])],
                             columns=rr.Transform3D.columns(translation=self.poses[1],
                                                            quaternion=np.array(self.poses[2])))
        if self.mpc[0]:   # one strip per row
            rec.send_columns("world/mpc", indexes=[rr.TimeColumn(TIMELINE, duration=self.mpc[0])],
                             columns=rr.LineStrips3D.columns(strips=self.mpc[1]))
            rec.log("world/mpc", rr.LineStrips3D.from_fields(colors=MPC_COLOUR, radii=0.08), static=True)
        self.series, self.poses, self.mpc = {}, ([], [], []), ([], [])

    def on_end(self, row: dict[str, Any]) -> None:
        rr = self.rr
        if self.rec is None:   # the run failed before its world existed
            self._open(None)
        start = time.perf_counter()
        self._send_buffers()
        rec = self.rec
        end_t = row.get("sim_time_s")
        if end_t is None:
            end_t = float(self.world.time) if self.world is not None else 0.0
        self._time(end_t)
        collision = getattr(self.world, "collision", None) if self.world is not None else None
        if collision is not None:
            self._time(collision.time)
            pos = np.asarray(collision.position, dtype=float)[:2]
            rec.log("world/collision", rr.Points3D([_z(pos, 0.5)], colors=(255, 0, 0), radii=0.6,
                                                   labels=[f"impact {collision.impact_speed:.2f} m/s"]))
            rec.log("events/log", rr.TextLog(
                f"collision with {collision.actor_kind} (actor {collision.actor_id}) "
                f"at t = {collision.time:.2f} s, "
                f"impact speed {collision.impact_speed:.2f} m/s", level="WARN"))
            rec.log("scalars/impact_speed_mps", rr.Scalars(float(collision.impact_speed)))
        if row.get("nns") is not None:
            rec.log("scalars/nns", rr.Scalars(float(row["nns"])))
        if row.get("progress") is not None:
            rec.log("scalars/progress", rr.Scalars(float(row["progress"])))
        if row.get("status") == "error":
            first = str(row.get("error") or "").strip().splitlines()
            rec.log("events/log", rr.TextLog(f"run error: {first[0] if first else '?'}", level="ERROR"))
        else:
            nns = row.get("nns")
            prog = row.get("progress")
            rec.log("events/log", rr.TextLog(
                f"run ended at t = {end_t:.2f} s: NNS {'-' if nns is None else f'{nns:.2f}'}, "
                f"progress {'-' if prog is None else f'{prog:.2f}'}", level="INFO"))
        rec.flush()
        rec.disconnect()   # closes the file sink: the .rrd is complete
        self.log_seconds += time.perf_counter() - start
        self.rec = None
        self.world = None

    # ------------------------------------------------------------------ parts
    def _log_actors(self, world: Any) -> None:
        rr = self.rr
        actors = world.actor_states()
        if not actors:
            return
        self.rec.log("world/actors", rr.Boxes3D(
            centers=[[a.x, a.y, a.z] for a in actors],
            half_sizes=[[a.length / 2, a.width / 2, a.height / 2] for a in actors],
            quaternions=_yaw_quat(np.array([a.yaw for a in actors])),
            colors=[TARGET_COLOUR if a.target else ACTOR_COLOUR for a in actors],
            labels=[f"{a.kind} {a.actor_id}" for a in actors]))

    def _log_aux(self, aux: Any, e2w: np.ndarray) -> None:
        rr, rec = self.rr, self.rec
        if aux is None:
            return
        heading = math.atan2(e2w[1, 0], e2w[0, 0])
        if aux.boxes is not None and len(aux.boxes):
            b = np.asarray(aux.boxes, dtype=float).reshape(-1, 7)
            centres = _ego_to_world(e2w, b[:, :2])
            ids = aux.track_ids if aux.track_ids is not None else np.arange(len(b))
            classes = aux.box_classes or ["?"] * len(b)
            scores = aux.box_scores if aux.box_scores is not None else np.ones(len(b))
            rec.log("world/detections", rr.Boxes3D(
                centers=np.concatenate([centres, b[:, 2:3]], axis=1), half_sizes=b[:, 3:6] / 2,
                quaternions=_yaw_quat(b[:, 6] + heading), colors=DETECTION_COLOUR,
                labels=[f"#{int(i)} {c} {s:.2f}" for i, c, s in zip(ids, classes, scores, strict=False)]))
        else:
            rec.log("world/detections", rr.Clear(recursive=False))
        if aux.motion is not None and len(aux.motion):
            motion = np.asarray(aux.motion, dtype=float)                  # (N, M, T, 2)
            best = (np.argmax(np.asarray(aux.motion_scores), axis=1) if aux.motion_scores is not None
                    else np.zeros(len(motion), dtype=int))
            paths = motion[np.arange(len(motion)), best]                   # (N, T, 2)
            if aux.boxes is not None and len(aux.boxes) == len(paths):
                paths = np.concatenate([np.asarray(aux.boxes, dtype=float)[:, None, :2], paths], axis=1)
            rec.log("world/motion", rr.LineStrips3D(list(_z(_ego_to_world(e2w, paths), 0.1)),
                                                    colors=MOTION_COLOUR, radii=0.06))
        if aux.plan_modes is not None and len(aux.plan_modes):
            modes = np.asarray(aux.plan_modes, dtype=float)
            modes = np.concatenate([np.zeros((len(modes), 1, 2)), modes], axis=1)
            rec.log("world/plan_modes", rr.LineStrips3D(list(_z(_ego_to_world(e2w, modes), 0.1)),
                                                        colors=(0, 120, 60), radii=0.03))


def encode_jpeg(image: np.ndarray, quality: int = JPEG_QUALITY) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes."""
    import cv2
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f"JPEG encoding failed for an image of shape {image.shape}")
    return buf.tobytes()


def ego_body(world: Any) -> tuple[float, float, float, float]:
    """The ego car's length, width, height and footprint centre ahead of the rear axle, m."""
    p = getattr(world, "params", None)
    if p is None:
        from worlds.vehicle import VehicleParams
        p = VehicleParams()
    return float(p.length), float(p.width), float(p.height), float(p.length / 2 - p.rear_overhang)


def lateral_error(xy: np.ndarray, x: float, y: float) -> float:
    """Distance, m, from (x, y) to the reference polyline xy (N, 2)."""
    pts = np.asarray(xy, dtype=float)
    p = np.array([x, y])
    a, b = pts[:-1], pts[1:]
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    u = np.clip(np.einsum("ij,ij->i", p - a, ab) / denom, 0.0, 1.0)
    d = np.linalg.norm(a + u[:, None] * ab - p, axis=1)
    return float(d.min()) if len(d) else float(np.linalg.norm(pts[0] - p))


def default_blueprint():
    """Cameras on top (front row, back row), the bird's-eye scene and the scalars below."""
    import rerun.blueprint as rrb
    front = ["CAM_FRONT_LEFT", "CAM_FRONT", "CAM_FRONT_RIGHT"]
    back = ["CAM_BACK_LEFT", "CAM_BACK", "CAM_BACK_RIGHT"]
    cams = rrb.Vertical(
        rrb.Horizontal(*[rrb.Spatial2DView(origin=f"cameras/{c}", name=c) for c in front]),
        rrb.Horizontal(*[rrb.Spatial2DView(origin=f"cameras/{c}", name=c) for c in back]),
    )
    bev = rrb.Spatial3DView(
        origin="world", name="bird's-eye",
        eye_controls=rrb.EyeControls3D(position=[-25.0, 0.0, 60.0], look_target=[15.0, 0.0, 0.0],
                                       eye_up=[0.0, 0.0, 1.0], tracking_entity="world/ego"))
    side = rrb.Vertical(
        rrb.TimeSeriesView(origin="scalars", name="signals"),
        rrb.TextLogView(origin="events", name="events"),
        row_shares=[3, 1],
    )
    return rrb.Blueprint(
        rrb.Vertical(cams, rrb.Horizontal(bev, side, column_shares=[3, 2]), row_shares=[2, 3]),
        collapse_panels=True,
    )


# ---------------------------------------------------------------------- logging overhead

def measure_overhead(campaign_path: str, repeats: int = 5, checkpoint: str | None = None,
                     out_dir: str = "/tmp/bridgead-rerun-overhead") -> dict[str, float]:
    """Wall time of the same closed-loop run (the campaign's first job, the planner run only,
    not its no_action reference) without and with the recorder, alternating, `repeats` each;
    returns the medians and their ratio. With the `bridgead` planner and no trained
    checkpoint, untrained weights of the shipped configuration cost the same per frame."""
    import os
    import statistics

    from campaigns.jobs import plan_jobs
    from campaigns.planners import build_planner
    from campaigns.runner import draw_jitter, simulate
    from campaigns.schema import load_campaign

    campaign = load_campaign(campaign_path)
    job = plan_jobs(campaign)[0]
    scenario = campaign.scenario(job.scenario_id)
    draw = draw_jitter(scenario, job.seed, 0)
    if campaign.planner.name == "bridgead" and checkpoint is None:
        try:
            planner = build_planner(campaign.planner.model_dump())
        except (RuntimeError, ValueError):
            from bridgead.adapter import BridgeADPlanner
            planner = BridgeADPlanner(checkpoint=None, config=campaign.planner.config or "cpu",
                                      allow_random_init=True)
    else:
        spec = campaign.planner.model_dump()
        if checkpoint is not None:
            spec["checkpoint"] = checkpoint
        planner = build_planner(spec)
    factory = RerunRecorderFactory(out_dir)
    plain, logged, log_s = [], [], []
    simulate(campaign, scenario, draw, planner, float("inf"))          # warm-up (imports, first render)
    for _ in range(repeats):
        start = time.perf_counter()
        simulate(campaign, scenario, draw, planner, float("inf"))
        plain.append(time.perf_counter() - start)
        recorder = factory(job)
        start = time.perf_counter()
        simulate(campaign, scenario, draw, planner, float("inf"), hooks=recorder, job=job)
        recorder.on_end({"status": "ok"})
        logged.append(time.perf_counter() - start)
        log_s.append(recorder.log_seconds)
    size = os.path.getsize(recorder.path)
    return {"run_wall_s_p50": statistics.median(plain), "run_wall_rerun_s_p50": statistics.median(logged),
            "rerun_overhead_ratio": statistics.median(logged) / statistics.median(plain),
            "rerun_log_s_p50": statistics.median(log_s), "rrd_bytes": float(size), "repeats": float(repeats)}


OVERHEAD_CAMPAIGN = """
name: rerun-overhead
seed: 1
runs_per_scenario: 1
duration_s: 6
planner: {name: bridgead}
controller: {name: mpc}
scenarios:
  - id: parked-car
    type: stationary
    world: straight
    ego: {speed_mps: 10}
    actors:
      - kind: car
        target: true
        waypoints: [[0.0, 80.0, 0.0]]
"""


def bench_section(quick: bool = False) -> dict[str, float]:
    """Figures for `bridgead bench` (a campaigns section may merge them): the recorder's
    overhead on a 6 s `bridgead` run, medians of 2 (quick) or 5 alternating repeats."""
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "overhead.yaml"
        path.write_text(OVERHEAD_CAMPAIGN)
        return measure_overhead(str(path), repeats=2 if quick else 5, out_dir=str(Path(tmp) / "out"))


if __name__ == "__main__":
    import argparse
    import json
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch
    import torch._dynamo  # noqa: F401  (before any EGL context: DESIGN.md, known pitfalls)
    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description="rerun logging overhead of one closed-loop run")
    parser.add_argument("campaign", nargs="?", help="campaign YAML (default: a 6 s bridgead run)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--checkpoint", default=None)
    cli = parser.parse_args()
    if cli.campaign is None:
        print(json.dumps(bench_section(quick=cli.repeats < 5)))
    else:
        print(json.dumps(measure_overhead(cli.campaign, cli.repeats, cli.checkpoint)))
