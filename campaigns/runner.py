"""One closed-loop run (DESIGN.md, "Observation -> plan -> control", "Scoring").

`execute_run(campaign, job, options)` draws the run's jitter, drives the `no_action`
reference through the campaign's tracker on the physical car (redrawing threat draws
whose reference run does not collide), then the campaign's planner on the accepted draw,
then the `expert` reference on it (as far as the run went), and returns one `runs` row. The two
references come from the reference cache when it has them (campaigns.references). Run
errors (planner exception, NaN plan, physics divergence, wall-clock timeout, no colliding
reference draw) become an `error` row, never an exception.

Run length (campaigns.run_length): a run past duration_s goes on while a target is
unresolved, capped; the expert reference runs as far as the planner's run went (it
measures the distance a careful driver covers by the time that run ended).

The loop itself (time ownership, plan -> reference, the period, divergence and timeout
checks) is campaigns.loop's, shared with data generation (which keeps its own fixed
length); this module adds what a campaign run measures (`_RunMetrics`) and the safety layer.
"""

from __future__ import annotations

import json
import math
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bridgead.interface import Planner
from bridgead.planar import corners_distance, corners_overlap_many, rectangle
from campaigns.hooks import RunHooks
from campaigns.jobs import RunJob, draw_rng
from campaigns.loop import Extension, LoopEnd, LoopHooks, run_loop
from campaigns.metrics import COMFORT_COLUMNS, TTC_THRESHOLD_S, driving_score_columns
from campaigns.metrics import nns as nns_score
from campaigns.observation import build_observation
from campaigns.planners import build_planner, needs_images
from campaigns.references import ReferenceCache, default_cache_dir, reference_key, tracker_identity
from campaigns.run_length import EXTENSION_CAP_S, ThreatWatch, extension_steps
from campaigns.safety import build_safety
from campaigns.schema import THREAT_TYPES, Campaign, ScenarioSpec
from campaigns.world_adapter import world_name

TRAJECTORY_HZ = 10.0   # stored trajectories (plots)
# The driving score's measurements run at nuPlan's 10 Hz: time-to-collision checks and the
# comfort signals (docs/campaigns.md "Scores").
SCORE_DT = 0.1
TTC_STEP_S = 0.1                 # projection step of the time-to-collision check (nuPlan's)
EGO_STOPPED_MPS = 5e-3           # nuPlan: no time to collision while the ego stands still
SAVGOL_WINDOW, SAVGOL_ORDER = 5, 2   # nuPlan's Savitzky-Golay filter of its 10 Hz signals


class ReferenceMissError(RuntimeError):
    """No jitter draw made the no_action reference collide."""


@dataclass
class RunOptions:
    """How runs execute (not what they are: that is the campaign)."""

    hooks_factory: Callable[[RunJob], RunHooks] | None = None
    timeout_s: float | None = None          # per-run wall clock; None: the campaign's run_timeout_s
    keep_trajectory: bool = True            # return "_trajectory" with the row (for plots)
    torch_threads: int = 1
    # Reference cache DIR (campaigns.references); None: no cache. Default: the environment's.
    reference_cache: str | None = field(default_factory=lambda: str(default_cache_dir()))


@dataclass
class Draw:
    """One jitter draw: per-actor offsets in (s, l, yaw, time)."""

    attempt: int
    offsets: list[dict[str, float]] = field(default_factory=list)


def draw_jitter(scenario: ScenarioSpec, seed: int, attempt: int) -> Draw:
    """Uniform +-amplitude per actor and field; four numbers per actor are drawn even
    for zero amplitudes so that streams do not shift between scenarios' variants."""
    rng = draw_rng(seed, attempt)
    offsets = []
    for actor in scenario.actors:
        u = rng.uniform(-1.0, 1.0, size=4)
        j = actor.jitter
        offsets.append({"s_m": float(u[0] * j.s_m), "l_m": float(u[1] * j.l_m),
                        "yaw_deg": float(u[2] * j.yaw_deg), "time_s": float(u[3] * j.time_s)})
    return Draw(attempt, offsets)


def actor_specs(scenario: ScenarioSpec, draw: Draw) -> list[Any]:
    """worlds.ActorSpec of every actor with the draw's offsets applied."""
    from worlds import ActorSpec
    specs = []
    for i, (actor, off) in enumerate(zip(scenario.actors, draw.offsets, strict=True)):
        wps = shift_waypoints(actor.waypoints, off["s_m"], off["l_m"], off["time_s"])
        yaw = math.radians(actor.yaw_deg + off["yaw_deg"])
        specs.append(ActorSpec(kind=actor.kind, waypoints=wps, yaw=yaw, target=actor.target, actor_id=i + 1))
    return specs


def shift_waypoints(waypoints, ds: float, dl: float, dt: float) -> list[tuple[float, float, float]]:
    """Waypoints moved by (ds, dl) m and their motion delayed by dt s. When the delay is
    negative and puts waypoints before t = 0, the script starts at t = 0 where it would be
    then. When it is positive and the script begins moving, the actor spends the delay
    coming along its first segment's line at that segment's velocity: it reaches the
    first waypoint dt late, moving, instead of standing there until dt and setting off
    at full speed at once (a car crossing at 9 m/s seen at rest for 0.2 s, val-0082)."""
    t = np.array([w[0] for w in waypoints], dtype=float) + dt
    s = np.array([w[1] for w in waypoints], dtype=float) + ds
    l = np.array([w[2] for w in waypoints], dtype=float) + dl
    if len(t) > 1 and dt > 0.0 and (s[1] != s[0] or l[1] != l[0]):
        back = dt / (t[1] - t[0])     # the first segment extended back over the delay
        t = np.concatenate([[t[0] - dt], t])
        s = np.concatenate([[s[0] - (s[1] - s[0]) * back], s])
        l = np.concatenate([[l[0] - (l[1] - l[0]) * back], l])
    if len(t) == 1 or t[0] >= 0.0:
        return [(float(max(a, 0.0)), float(b), float(c)) for a, b, c in zip(t, s, l, strict=True)]
    out = [(0.0, float(np.interp(0.0, t, s)), float(np.interp(0.0, t, l)))]
    out += [(float(a), float(b), float(c)) for a, b, c in zip(t, s, l, strict=True) if a > 0.0]
    return out


# ---------------------------------------------------------------------- one simulation

@dataclass
class SimResult:
    collided: bool = False
    collision: Any = None
    sim_time: float = 0.0
    times: np.ndarray | None = None          # (K,) control-rate sample times
    s_route: np.ndarray | None = None        # (K,) ego station along its route
    ego_xy: list = field(default_factory=list)      # 10 Hz (x, y, yaw)
    target_xy: list = field(default_factory=list)   # 10 Hz (x, y, yaw) or empty
    offroad_steps: int = 0
    control_dt: float = 0.05
    min_target_distance: float | None = None
    max_abs_jerk: float = 0.0
    max_lat_accel: float = 0.0
    max_lateral_offset: float = 0.0
    oncoming_steps: int = 0                  # control steps with the ego's centre beyond the centre line
    min_ttc_s: float | None = None           # least projected time to collision below TTC_THRESHOLD_S
    comfort: dict = field(default_factory=dict)   # COMFORT_COLUMNS -> the run's filtered extremes
    tracker_fallbacks: int = 0
    planner_ms: list = field(default_factory=list)
    controller_ms: list = field(default_factory=list)
    render_ms: list = field(default_factory=list)
    wall_s: float = 0.0
    steps: int = 0                           # physics steps driven
    ctrl_every: int = 1                      # physics steps per control step
    # "run": every figure above; "distance": only what a progress reference is read for
    # (collision, sim_time, steps, times, s_route; the rest at its defaults), see MEASURES.
    measured: str = "run"


class _RunMetrics(LoopHooks):
    """The campaign's per-run figures, at the control rate (and 10 Hz trajectories),
    passing each event on to the run's RunHooks."""

    def __init__(self, world, route, target_id: int | None, traj_every: int, res: SimResult,
                 hooks: RunHooks | None):
        self.world, self.route, self.target_id = world, route, target_id
        self.distance_only = res.measured == "distance"   # stations and times only (MEASURES)
        self.step_every = traj_every   # the loop calls on_step (the trajectory samples) at this period
        self.res, self.hooks = res, hooks
        self.times: list[float] = []
        self.stations: list[float] = []
        self.vels: list[Any] = []
        # The centre line's offset from the route (the ego's lane centre): world geometry.
        self.centre_line_l = world.layout.lanes.centre_line_l
        self.score_samples: list[tuple[float, float, float]] = []   # 10 Hz (t, vx, yaw rate)
        self.next_score_t = 0.0
        self._actors: tuple[float, list] | None = None    # (world time, world.actor_states() then)
        self.ego_reach = 0.5 * math.hypot(world.params.length, world.params.width)   # centre to corner, m

    def actor_states(self) -> list:
        """world.actor_states() now, read once per world time: a control step's gap and
        time-to-collision checks and the trajectory sample at the same physics step share it."""
        t = float(self.world.time)
        if self._actors is None or self._actors[0] != t:
            self._actors = (t, self.world.actor_states())
        return self._actors[1]

    def on_plan(self, t, observation, plan) -> None:
        if self.hooks is not None:
            self.hooks.on_plan(t, observation, plan)

    def on_control(self, t, state, actuation, reference, info) -> None:
        if self.hooks is not None:
            self.hooks.on_control(t, state, actuation, reference, info)
        res = self.res
        s_route, l_route = self.route.local_coordinates(np.array([state.x, state.y]))
        self.times.append(t)
        self.stations.append(float(s_route))
        self.vels.append(state.velocity_world)
        if self.distance_only:
            return
        res.max_lateral_offset = max(res.max_lateral_offset, abs(float(l_route)))
        res.max_lat_accel = max(res.max_lat_accel, abs(state.vx * state.yaw_rate))
        footprint = np.asarray(self.world.ego_footprint(), dtype=float)
        if self.world.is_offroad(footprint):
            res.offroad_steps += 1
        centre = footprint.mean(axis=0)
        _, l_centre = self.route.local_coordinates(centre)
        if l_centre > self.centre_line_l:
            res.oncoming_steps += 1
        if self.target_id is not None:
            res.min_target_distance = _target_gap(footprint, self.actor_states(), self.target_id,
                                                  res.min_target_distance, (centre, self.ego_reach))
        if t >= self.next_score_t - 1e-9:
            self.next_score_t = t + SCORE_DT
            self.score_samples.append((t, state.vx, state.yaw_rate))
            ttc = _time_to_collision(footprint, state, self.actor_states())
            if ttc is not None and (res.min_ttc_s is None or ttc < res.min_ttc_s):
                res.min_ttc_s = ttc

    def on_step(self, step, state) -> None:
        if self.distance_only:
            return
        _sample_trajectory(self.world, state, self.target_id, self.res,
                           self.actor_states() if self.target_id is not None else None)


def _build_safety(spec: dict[str, Any]):
    if spec.get("name", "none") == "none":
        return None
    return build_safety(spec)


# "threat": past duration_s while a target is unresolved (campaigns.run_length), capped;
# "steps": exactly `n_steps` physics steps, or to a collision (the expert reference, which
# needs to reach only as far as the run it is the reference of).
END_RULES = ("threat", "steps")
# "run": every figure of a run's row; "distance": the stations and times alone, what the
# expert reference is read for (its distance by a time: `_expert_distance`), which skips
# the per-step measurements (the rollout about a quarter faster; docs/campaigns.md,
# Performance).
MEASURES = ("run", "distance")


@dataclass
class Simulation:
    """One simulation's parts (`start_simulation`): the world, the tracker and what the run
    measures, ready for the loop (run_loop in `simulate`, or the gym environment stepping
    campaigns.loop.loop_steps). `finish_simulation` turns the loop's end into a SimResult;
    the caller closes the world."""

    world: Any
    tracker: Any
    route: Any
    n_steps: int
    extension: Extension | None
    metrics: _RunMetrics
    res: SimResult
    target_id: int | None
    privileged: bool
    images: bool
    wall0: float

    def observe(self, step: int, t: float):
        return build_observation(self.world, self.route, self.privileged, self.images)


def start_simulation(campaign: Campaign, scenario: ScenarioSpec, draw: Draw, privileged: bool, images: bool,
                     hooks: RunHooks | None = None, end_rule: str = "threat",
                     n_steps: int | None = None, run_seed: int = 0, measure: str = "run") -> Simulation:
    """Build the world of a draw, the campaign's tracker and the run's measurements (see
    `simulate`); the world is closed again if anything after it fails. run_seed: the seed of
    the run's light and actor looks (render.appearance random)."""
    if end_rule not in END_RULES:
        raise ValueError(f"end_rule must be one of {END_RULES}, got {end_rule!r}")
    if (end_rule == "steps") != (n_steps is not None):
        raise ValueError('n_steps is given with end_rule "steps", and only with it')
    if measure not in MEASURES:
        raise ValueError(f"measure must be one of {MEASURES}, got {measure!r}")
    from campaigns.appearance import keep_clear_points, run_appearance
    from controllers import build_tracker
    from worlds import build_world

    wall0 = time.perf_counter()
    classic = campaign.render.appearance == "classic"
    world = build_world(scenario.world, route=scenario.ego.route, actors=actor_specs(scenario, draw),
                        ego_speed=scenario.ego.speed_mps,
                        render_size=(campaign.render.width, campaign.render.height),
                        appearance=run_appearance(campaign, scenario, run_seed),
                        keep_clear=None if classic else keep_clear_points(scenario))
    try:
        tracker = build_tracker(campaign.controller.name, campaign.controller.config)
        route = world.route
        dt = float(world.dt)
        if n_steps is None:
            n_steps = int(round(campaign.duration_of(scenario) / dt))
        traj_every = max(1, int(round(1.0 / (TRAJECTORY_HZ * dt))))
        target_id = next((i + 1 for i, a in enumerate(scenario.actors) if a.target), None)

        extension = None
        if end_rule == "threat":
            n_extra = extension_steps(dt)
            watch = ThreatWatch(world, n_steps * dt, (n_steps + n_extra) * dt)
            extension = Extension(n_extra, watch.unresolved) if watch.targets else None

        res = SimResult(measured=measure)
        metrics = _RunMetrics(world, route, target_id, traj_every, res, hooks)
        return Simulation(world, tracker, route, n_steps, extension, metrics, res, target_id, privileged,
                          images, wall0)
    except BaseException:
        world.close()
        raise


def finish_simulation(sim: Simulation, end: LoopEnd) -> SimResult:
    """The SimResult of a simulation whose loop ended with `end` (final samples, jerk, comfort)."""
    world, route, res, metrics, target_id = sim.world, sim.route, sim.res, sim.metrics, sim.target_id
    state = end.state
    res.control_dt, res.tracker_fallbacks = end.control_dt, end.tracker_fallbacks
    res.planner_ms, res.controller_ms, res.render_ms = end.planner_ms, end.controller_ms, end.render_ms
    res.collided, res.collision = end.collision is not None, end.collision
    res.sim_time = float(world.time)
    res.steps = int(round(res.sim_time / float(world.dt)))
    res.ctrl_every = max(1, int(round(end.control_dt / float(world.dt))))
    times, stations, vels = metrics.times, metrics.stations, metrics.vels
    # Final sample, so that distance and trajectories reach the end of the run.
    s_route, _ = route.local_coordinates(np.array([state.x, state.y]))
    times.append(res.sim_time)
    stations.append(float(s_route))
    vels.append(state.velocity_world)
    res.times, res.s_route = np.array(times), np.array(stations)
    if not metrics.distance_only:
        actors = world.actor_states() if target_id is not None else None
        _sample_trajectory(world, state, target_id, res, actors)
        if target_id is not None:
            res.min_target_distance = _target_gap(np.asarray(world.ego_footprint(), dtype=float), actors,
                                                  target_id, res.min_target_distance)
        # Jerk from the control-rate samples only: the final sample carries the contact impulse.
        res.max_abs_jerk = _max_jerk(np.array(times[:-1]), np.array(vels[:-1]))
        res.comfort = comfort_extremes(np.array(metrics.score_samples, dtype=float).reshape(-1, 3))
    res.wall_s = time.perf_counter() - sim.wall0
    return res


def simulate(campaign: Campaign, scenario: ScenarioSpec, draw: Draw, planner, deadline: float,
             hooks: RunHooks | None = None, safety=None, job: RunJob | None = None,
             end_rule: str = "threat", n_steps: int | None = None, run_seed: int | None = None,
             measure: str = "run") -> SimResult:
    """Drive one run through the shared loop (campaigns.loop); raises on run errors (the
    caller turns them into error rows). end_rule: END_RULES (n_steps, physics steps, with
    "steps" only). run_seed: the seed of the run's light and actor looks (render.appearance
    random; None: job's seed, else 0). measure: MEASURES. The hooks' optional
    `on_loop_end(world)` sees the world after the last step, before it closes."""
    if run_seed is None:
        run_seed = job.seed if job is not None else 0
    sim = start_simulation(campaign, scenario, draw, bool(getattr(planner, "privileged", False)),
                           needs_images(planner), hooks, end_rule, n_steps, run_seed, measure)
    world = sim.world
    try:
        end = run_loop(world, sim.tracker, planner, sim.n_steps, sim.observe, hooks=sim.metrics,
                       plan_filter=safety, deadline=deadline,
                       on_start=None if hooks is None else lambda: hooks.on_start(world, scenario, job),
                       extension=sim.extension)
        if hooks is not None and hasattr(hooks, "on_loop_end"):
            hooks.on_loop_end(world)
        return finish_simulation(sim, end)
    finally:
        world.close()


# m: a gap bound must exceed the best gap by this much before the gap is left unmeasured
# (far above the measured gap's rounding, so the minimum is bitwise the measured one's).
_GAP_BOUND_SLACK_M = 1e-6


def _target_gap(footprint: np.ndarray, actors, target_id: int, best: float | None,
                reach: tuple[np.ndarray, float] | None = None) -> float | None:
    """The smaller of `best` and the gap, m, between the ego's footprint (4, 2) and the
    target's (among `actors`, the world's actor_states() now). reach: the footprint's centre
    (2,) and its distance to a corner, m; with it the gap is measured only where it may be
    below `best` (two rectangles are no closer than their centres less both such reaches)."""
    for a in actors:
        if a.actor_id == target_id:
            if best is not None and reach is not None:
                (cx, cy), r = reach
                bound = math.hypot(a.x - cx, a.y - cy) - r - 0.5 * math.hypot(a.length, a.width)
                if bound > best + _GAP_BOUND_SLACK_M:
                    return best
            gap = corners_distance(footprint, rectangle(a.x, a.y, a.length, a.width, a.yaw))
            return gap if best is None else min(best, gap)
    return best


def _sample_trajectory(world, state, target_id, res: SimResult, actors=None) -> None:
    """Append the ego's (and the target's, from `actors`: world.actor_states() now) pose."""
    res.ego_xy.append((float(world.time), state.x, state.y, state.yaw))
    if target_id is not None:
        for a in actors:
            if a.actor_id == target_id:
                res.target_xy.append((float(world.time), a.x, a.y, a.yaw, a.length, a.width))


# The projection times of the time-to-collision check, s (as (T, 1, 1) for moving corners).
_TTC_TIMES = np.arange(0.0, TTC_THRESHOLD_S, TTC_STEP_S)
_TTC_STEPS = _TTC_TIMES[:, None, None]


def _time_to_collision(footprint: np.ndarray, state, actors) -> float | None:
    """The least time t in [0, TTC_THRESHOLD_S) at TTC_STEP_S steps at which the ego's and an
    actor's footprints, each moved on at its present velocity, overlap (None: none does).
    As nuPlan's time_to_collision_within_bound: no check while the ego stands still, and
    actors behind the ego (centre behind its rear bumper) are ignored: they are the ones
    that would run into it. All projection times of an actor are checked in one
    corners_overlap_many call (bitwise the one-time-at-a-time answers); an actor is checked
    only at times before the least hit so far."""
    if state.speed < EGO_STOPPED_MPS:
        return None
    v_ego = state.velocity_world
    heading = np.array([math.cos(state.yaw), math.sin(state.yaw)])
    rear = float(np.min((footprint - footprint.mean(axis=0)) @ heading))   # rear bumper, m
    centre = footprint.mean(axis=0)
    ego_moved = footprint + v_ego * _TTC_STEPS                              # (T, 4, 2)
    best = len(_TTC_TIMES)                                                   # index of the least hit
    for a in actors:
        if best == 0:
            break
        if float((np.array([a.x, a.y]) - centre) @ heading) < rear:
            continue
        box = rectangle(a.x, a.y, a.length, a.width, a.yaw)
        v_a = np.array([a.vx, a.vy])
        hits = corners_overlap_many(ego_moved[:best], box + v_a * _TTC_STEPS[:best])
        if hits.any():
            best = int(np.argmax(hits))
    return float(_TTC_TIMES[best]) if best < len(_TTC_TIMES) else None


def comfort_extremes(samples: np.ndarray) -> dict[str, float]:
    """The COMFORT_COLUMNS extremes from 10 Hz samples (K, 3) of (t, vx, yaw rate), as
    nuPlan's comfort signals: each filtered, and differentiated, by a Savitzky-Golay filter
    (window 5, order 2); longitudinal acceleration d vx/dt, lateral vx * yaw rate, jerk the
    derivative of the acceleration's magnitude, longitudinal jerk that of the longitudinal
    acceleration, yaw acceleration that of the yaw rate. Too few samples to filter give zeros."""
    from scipy.signal import savgol_filter
    if len(samples) < SAVGOL_WINDOW:
        return dict.fromkeys(COMFORT_COLUMNS, 0.0)
    dt = float(np.median(np.diff(samples[:, 0])))

    def smooth(y: np.ndarray, order: int = 0) -> np.ndarray:
        return savgol_filter(y, SAVGOL_WINDOW, SAVGOL_ORDER, deriv=order, delta=dt)

    vx, yaw_rate = samples[:, 1], samples[:, 2]
    lon_accel = smooth(vx, 1)
    lat_accel = smooth(vx * yaw_rate)
    return {
        "comfort_min_lon_accel_mps2": float(lon_accel.min()),
        "comfort_max_lon_accel_mps2": float(lon_accel.max()),
        "comfort_max_abs_lat_accel_mps2": float(np.abs(lat_accel).max()),
        "comfort_max_abs_jerk_mps3": float(np.abs(smooth(np.hypot(lon_accel, lat_accel), 1)).max()),
        "comfort_max_abs_lon_jerk_mps3": float(np.abs(smooth(lon_accel, 1)).max()),
        "comfort_max_abs_yaw_rate_radps": float(np.abs(smooth(yaw_rate)).max()),
        "comfort_max_abs_yaw_accel_radps2": float(np.abs(smooth(yaw_rate, 1)).max()),
    }


def _max_jerk(t: np.ndarray, v: np.ndarray) -> float:
    """Max |jerk| (m/s^3) from control-rate world velocities (K, 2): two finite differences."""
    if len(t) < 4:
        return 0.0
    dt = np.diff(t)
    keep = dt > 1e-6
    acc = np.diff(v, axis=0)[keep] / dt[keep, None]
    ta = 0.5 * (t[1:] + t[:-1])[keep]
    dta = np.diff(ta)
    ok = dta > 1e-6
    jerk = np.linalg.norm(np.diff(acc, axis=0)[ok], axis=1) / dta[ok]
    return float(jerk.max()) if jerk.size else 0.0


def _distance_driven(res: SimResult, until: float) -> float:
    s = np.interp(until, res.times, res.s_route)
    return float(s - res.s_route[0])


def _expert_distance(expert: SimResult, until: float) -> float:
    """Distance the expert reference drove by time `until`. It runs to the control step at
    or after the end of the planner's run, so it covers `until`, unless it collided
    earlier: then its distance at the collision is held (it got no further)."""
    return _distance_driven(expert, min(until, float(expert.times[-1])))


def _reference_distance(ref: SimResult, until: float, cruise: float) -> float:
    """Distance the no_action run drove by time `until`; past its end (its collision) it
    would have kept the initial speed, so extend it at that speed."""
    end = float(ref.times[-1])
    if until <= end:
        return _distance_driven(ref, until)
    return _distance_driven(ref, end) + cruise * (until - end)


# ---------------------------------------------------------------------- one run

def _base_row(campaign: Campaign, scenario: ScenarioSpec, job: RunJob) -> dict[str, Any]:
    return {"scenario_id": job.scenario_id, "type": scenario.type, "run_index": job.run_index,
            "seed": job.seed, "world": world_name(scenario.world), "route": scenario.ego.route,
            "ego_speed_mps": scenario.ego.speed_mps, "planner": campaign.planner.name,
            "controller": campaign.controller.name, "safety": campaign.safety.name}


def _jitter_columns(scenario: ScenarioSpec, draw: Draw) -> dict[str, Any]:
    out: dict[str, Any] = {"jitter_json": [{"kind": a.kind, "target": a.target, **o}
                                           for a, o in zip(scenario.actors, draw.offsets, strict=True)],
                           "redraws": draw.attempt}
    for a, o in zip(scenario.actors, draw.offsets, strict=True):
        if a.target:
            out.update({"jitter_s_m": o["s_m"], "jitter_l_m": o["l_m"], "jitter_yaw_deg": o["yaw_deg"],
                        "jitter_time_s": o["time_s"]})
    return out


def _collision_columns(res: SimResult, target_id: int | None) -> dict[str, Any]:
    c = res.collision
    if c is None:
        return {"collided": False, "v_i": None, "collision_time_s": None, "collision_actor_kind": None,
                "collision_with_target": None}
    return {"collided": True, "v_i": float(c.impact_speed), "collision_time_s": float(c.time),
            "collision_actor_kind": str(c.actor_kind),
            "collision_with_target": target_id is not None and int(c.actor_id) == target_id}


def _trajectory_payload(res: SimResult, ref: SimResult | None) -> dict[str, Any]:
    out = {"ego": np.array(res.ego_xy, dtype=float), "target": np.array(res.target_xy, dtype=float)}
    if res.collision is not None:
        out["collision"] = np.asarray(res.collision.position, dtype=float)[:2]
    if ref is not None:
        out["ref_ego"] = np.array(ref.ego_xy, dtype=float)
        if ref.collision is not None:
            out["ref_collision"] = np.asarray(ref.collision.position, dtype=float)[:2]
    return out


_WORKER_PLANNER: dict[str, Planner] = {}     # this process's planner, by its spec


def worker_planner(spec: dict[str, Any]) -> Planner:
    """The planner for `spec`, built once per process (a worker loads its checkpoint once)
    and kept across its runs; the loop's `planner.reset()` starts each run afresh. A
    process keeps only the planner of the last spec it was asked for."""
    key = json.dumps(spec, sort_keys=True, default=str)
    planner = _WORKER_PLANNER.get(key)
    if planner is None:
        _WORKER_PLANNER.clear()
        planner = _WORKER_PLANNER[key] = build_planner(spec)
    return planner


def reference_rollout(kind: str, campaign: Campaign, scenario: ScenarioSpec, seed: int, draw: Draw,
                      deadline: float, cache: ReferenceCache | None, until_steps: int | None = None
                      ) -> SimResult:
    """The `no_action` or `expert` reference of a draw: from the cache when it holds it,
    else simulated (and stored). Only finished rollouts are stored: a run error raises.

    no_action runs by the threat rule (to its collision, the run's v_r). The expert runs
    `until_steps` physics steps (`expert_reference_steps`: to the control step at or after
    the end of the run it is the reference of): a cached expert rollout that reached at
    least as far, or that collided (it would get no further), serves; a longer one is the
    same rollout up to there, the loop being deterministic, so its samples up to that
    control step are the shorter one's and the rows do not depend on which the cache held.
    The expert's rollout measures its stations and times only (MEASURES "distance"): the
    loop is the same, so they are bitwise those of a fully measured run (a cached expert
    run of the expert planner serves as well)."""
    from campaigns.planners.expert import ExpertPlanner
    from campaigns.planners.simple import NoActionPlanner

    # (planner, end rule, measure): no_action's rollout is also the no_action planner's own
    # run (its row), measured in full; the expert's is read for its distance alone.
    planners = {"no_action": (NoActionPlanner, "threat", "run"),
                "expert": (ExpertPlanner, "steps", "distance")}
    if kind not in planners:
        raise ValueError(f"unknown reference {kind!r}; known: {', '.join(planners)}")
    planner_cls, end_rule, measure = planners[kind]
    if (end_rule == "steps") != (until_steps is not None):
        raise ValueError(f"the {kind} reference takes until_steps" if kind == "expert"
                         else f"the {kind} reference takes no until_steps")
    key = None
    if cache is not None:
        key = _cache_key(kind, end_rule, campaign, scenario, seed, draw)
        hit = cache.get(key)
        if isinstance(hit, SimResult) and (until_steps is None or hit.collided or hit.steps >= until_steps):
            return hit
    res = simulate(campaign, scenario, draw, planner_cls(), deadline, end_rule=end_rule, n_steps=until_steps,
                   run_seed=seed, measure=measure)
    if key is not None:
        _store(cache, key, res)
    return res


def _cache_key(kind: str, end_rule: str, campaign: Campaign, scenario: ScenarioSpec, seed: int,
               draw: Draw) -> dict[str, Any]:
    from campaigns.appearance import reference_identity
    return reference_key(kind, end_rule, scenario, seed, draw.attempt, campaign.duration_of(scenario),
                         EXTENSION_CAP_S,
                         tracker_identity(campaign.controller.name, campaign.controller.config),
                         appearance=reference_identity(campaign, scenario))


def _store(cache: ReferenceCache, key: dict[str, Any], res: SimResult) -> None:
    try:
        cache.put(key, res)
    except (OSError, TypeError, ValueError) as exc:   # a cache failure costs time, never the run
        warnings.warn(f"reference cache: not stored ({type(exc).__name__}: {exc})", stacklevel=2)


def expert_reference_steps(res: SimResult) -> int:
    """Physics steps the expert reference of run `res` drives: to the first control step at
    or after the run's end (a collision ends a run between control steps)."""
    return -(-res.steps // res.ctrl_every) * res.ctrl_every


@dataclass
class References:
    """A run's accepted draw and its two reference rollouts (`accept_draw`, then
    `expert_reference` once the run has ended)."""

    draw: Draw
    no_action: SimResult
    expert: SimResult
    v_r: float | None          # no_action's impact speed (threat runs), m/s


def accept_draw(campaign: Campaign, scenario: ScenarioSpec, job: RunJob, deadline: float,
                cache: ReferenceCache | None, row: dict[str, Any]) -> tuple[Draw, SimResult, float | None]:
    """Draw the run's jitter, redrawing threat draws whose no_action reference misses:
    (draw, no_action rollout, v_r). The draw's columns and `ref_wall_s` go into `row` (also
    when no draw collides: ReferenceMissError)."""
    is_threat = scenario.type in THREAT_TYPES
    ref, ref0 = None, time.perf_counter()
    for attempt in range(campaign.max_redraws + 1 if is_threat else 1):
        draw = draw_jitter(scenario, job.seed, attempt)
        ref = reference_rollout("no_action", campaign, scenario, job.seed, draw, deadline, cache)
        if ref.collided or not is_threat:
            break
    row.update(_jitter_columns(scenario, draw))
    row["ref_wall_s"] = time.perf_counter() - ref0     # both references, cache reads included
    if is_threat and not ref.collided:
        raise ReferenceMissError(
            f"no_action did not collide in {campaign.max_redraws + 1} jitter draws: the scenario's "
            f"threat is not timed to hit the ego (see docs/campaigns.md, redraw sweep)")
    return draw, ref, float(ref.collision.impact_speed) if ref.collided else None


def expert_reference(campaign: Campaign, scenario: ScenarioSpec, job: RunJob, draw: Draw, res: SimResult,
                     deadline: float, cache: ReferenceCache | None, row: dict[str, Any]) -> SimResult:
    """The expert reference (the progress reference) of run `res` on its draw, as far as
    that run went; its time is added to `row["ref_wall_s"]`. When the planner under test is
    the plain expert (no safety layer), its run is its own reference, as no_action's is, and
    it is stored as the draw's expert reference (the same rollout, to the run's end), so
    that other planners over the campaign need not simulate it again."""
    if campaign.planner.name == "expert" and campaign.safety.name == "none":
        if cache is not None:
            key = _cache_key("expert", "steps", campaign, scenario, job.seed, draw)
            hit = cache.get(key)
            if not (isinstance(hit, SimResult) and hit.steps >= res.steps):
                _store(cache, key, res)
        return res
    ref0 = time.perf_counter()
    expert = reference_rollout("expert", campaign, scenario, job.seed, draw, deadline, cache,
                               until_steps=expert_reference_steps(res))
    row["ref_wall_s"] += time.perf_counter() - ref0
    return expert


def score_row(row: dict[str, Any], scenario: ScenarioSpec, res: SimResult, refs: References, safety,
              keep_trajectory: bool) -> None:
    """Fill `row` with a finished run's figures: collision, NNS, progress, the extra
    metrics and the driving score."""
    is_threat = scenario.type in THREAT_TYPES
    ref, expert = refs.no_action, refs.expert
    if safety is not None:
        row["safety_stats"] = dict(safety.stats)   # what the layer did (mode switches, stops)
    end = res.sim_time
    dist = _distance_driven(res, end)
    ref_dist = _reference_distance(ref, end, scenario.ego.speed_mps)
    expert_dist = _expert_distance(expert, end)
    target_id = next((i + 1 for i, a in enumerate(scenario.actors) if a.target), None)
    row.update(_collision_columns(res, target_id))
    row.update({
        "status": "ok",
        "v_r": refs.v_r,
        "nns": nns_score(res.collided, row["v_i"], refs.v_r) if is_threat else None,
        "progress": dist / expert_dist if expert_dist > 1e-6 else None,
        "distance_m": dist, "ref_distance_m": ref_dist, "expert_distance_m": expert_dist,
        "sim_time_s": end,
        "offroad": res.offroad_steps > 0, "offroad_time_s": res.offroad_steps * res.control_dt,
        "min_target_distance_m": res.min_target_distance,
        "max_abs_jerk_mps3": res.max_abs_jerk, "max_lat_accel_mps2": res.max_lat_accel,
        "max_lateral_offset_m": res.max_lateral_offset, "tracker_fallbacks": res.tracker_fallbacks,
        "oncoming_time_s": res.oncoming_steps * res.control_dt, "min_ttc_s": res.min_ttc_s,
        **res.comfort,
        "planner_ms_mean": _mean(res.planner_ms), "planner_ms_max": max(res.planner_ms, default=None),
        "controller_ms_mean": _mean(res.controller_ms),
        "controller_ms_max": max(res.controller_ms, default=None),
        "render_ms_mean": _mean(res.render_ms), "error": None,
    })
    row.update(driving_score_columns(row))
    if keep_trajectory:
        row["_trajectory"] = _trajectory_payload(res, ref if res is not ref else None)


def base_row(campaign: Campaign, scenario: ScenarioSpec, job: RunJob) -> dict[str, Any]:
    """The identifying columns of a run's row."""
    return _base_row(campaign, scenario, job)


def execute_run(campaign: Campaign, job: RunJob, options: RunOptions | None = None) -> dict[str, Any]:
    """One run and its reference; returns a `runs` row (never raises for run errors)."""
    options = options or RunOptions()
    scenario = campaign.scenario(job.scenario_id)
    row = _base_row(campaign, scenario, job)
    wall0 = time.perf_counter()
    budget = options.timeout_s if options.timeout_s is not None else campaign.run_timeout_s
    hooks = options.hooks_factory(job) if options.hooks_factory is not None else None
    try:
        deadline = wall0 + budget
        cache = ReferenceCache(options.reference_cache) if options.reference_cache else None
        # 1. The no_action reference (redrawn until it collides, for threat families).
        draw, no_action, v_r = accept_draw(campaign, scenario, job, deadline, cache, row)

        # 2. The planner under test on the same draw (no_action is its own reference).
        safety = None
        if campaign.planner.name == "no_action" and campaign.safety.name == "none" and hooks is None:
            res = no_action
        else:
            planner = worker_planner(campaign.planner.model_dump())
            safety = _build_safety(campaign.safety.model_dump())
            try:
                res = simulate(campaign, scenario, draw, planner, deadline, hooks=hooks, safety=safety,
                               job=job)
            finally:
                # Optional planner hook: give back per-run resources (an http node's lease) now,
                # not whenever the garbage collector drops the planner.
                end_run = getattr(planner, "end_run", None)
                if callable(end_run):
                    end_run()
        # 3. The expert reference on the same draw, as far as the run went.
        expert = expert_reference(campaign, scenario, job, draw, res, deadline, cache, row)
        refs = References(draw, no_action, expert, v_r)
        score_row(row, scenario, res, refs, safety, options.keep_trajectory)
    except Exception as exc:  # a failed run is a row, never a crash of the campaign
        row.update({"status": "error", "error": f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"})
    row["wall_s"] = time.perf_counter() - wall0
    row["finished_at"] = time.time()
    if hooks is not None:
        try:
            hooks.on_end({k: v for k, v in row.items() if not k.startswith("_")})
        except Exception as exc:  # a broken logger must not lose the run
            row["error"] = (row.get("error") or "") + f"\nhook on_end failed: {exc}"
    return row


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None
