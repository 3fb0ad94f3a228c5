"""The privileged expert drives like a careful driver: no swerve, no crash where there is no threat.

The curve case (issue 19): an oncoming bus in its own lane in the bend. Its constant-velocity
track is a straight line in the world; read in route coordinates it cut across the ego lane
(l from +3.5 to -12.5 m over 6 s), so the expert saw its own lane blocked and the bus's lane
free, and swerved into the bus.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bridgead.interface import PLAN_DT, T_MOT, Command, EgoState, GroundTruth, Observation
from campaigns.jobs import plan_jobs
from campaigns.observation import route_ahead
from campaigns.planners.expert import ExpertConfig, ExpertPlanner, _quintic, _route_curvature
from campaigns.planners.route_frame import RouteFrame
from campaigns.runner import RunOptions, execute_run
from campaigns.schema import parse_campaign
from worlds.layouts import make_curve, make_straight

NCAP = Path(__file__).resolve().parents[1] / "campaigns" / "ncap.yaml"
BUS = (11.5, 2.6, 3.3)   # worlds.actors: length, width, height

CURVE_ONCOMING_BUS = """\
name: curve-oncoming-bus
seed: 0
runs_per_scenario: 3
duration_s: 8
planner: {name: expert}
controller: {name: mpc}
scenarios:
  - id: curve-oncoming-bus
    type: control
    world: curve
    ego: {speed_mps: 12}
    actors:   # oncoming in its own lane through the bend at 10 m/s
      - {kind: bus, waypoints: [[0, 110, 3.5], [12, -10, 3.5]], jitter: {s_m: 10, l_m: 0.3}}
"""


def ego_on_route(route, s_ego: float) -> np.ndarray:
    """ego2world (4, 4) of the ego on the reference line at s_ego, facing along it."""
    yaw = route.heading_at(s_ego)
    e2w = np.eye(4)
    e2w[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    e2w[:2, 3] = np.asarray(route.position(s_ego, 0.0))
    return e2w


def _oncoming_observation(route, s_ego: float, s_actor: float, l_actor: float, speed: float,
                          ego_speed: float = 12.0) -> Observation:
    """The ego on the reference line at s_ego; a bus at (s_actor, l_actor) driving against
    the route at `speed`, with a constant-velocity predicted_xy (what the runner fills)."""
    e2w = ego_on_route(route, s_ego)
    ego_xy, rot = e2w[:2, 3], e2w[:2, :2]
    xy = np.asarray(route.position(s_actor, l_actor))
    yaw_a = route.heading_at(s_actor) + np.pi
    vel = speed * np.array([np.cos(yaw_a), np.sin(yaw_a)])               # world
    steps = PLAN_DT * np.arange(1, T_MOT + 1)
    pred = ((xy[None] + vel[None] * steps[:, None]) - ego_xy) @ rot      # ego frame (T_MOT, 2)
    centre = (xy - ego_xy) @ rot
    box = [centre[0], centre[1], BUS[2] / 2, *BUS, yaw_a - route.heading_at(s_ego)]
    gt = GroundTruth(boxes=np.array([box]), classes=["bus"], velocities=(vel @ rot)[None],
                     ids=np.array([1]), is_target=np.array([False]), predicted_xy=pred[None])
    ego = EgoState(speed=ego_speed, velocity=np.array([ego_speed, 0.0]), acceleration=np.zeros(2),
                   yaw_rate=0.0, canbus=np.zeros(16))
    return Observation(timestamp=0.0, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                       route=route_ahead(route, s_ego), command=Command.STRAIGHT, ground_truth=gt)


@pytest.mark.parametrize("s_actor", [60.0, 90.0, 120.0])
def test_an_oncoming_vehicle_in_a_bend_keeps_its_lane_in_route_coordinates(s_actor):
    route = make_curve().routes["straight"]   # straight to s = 40 m, then a 100 m left bend
    obs = _oncoming_observation(route, 0.0, s_actor, 3.5, 10.0)
    expert = ExpertPlanner()
    frame = RouteFrame(obs.route)
    tracks = expert._actor_tracks(obs, frame)
    s0 = float(frame.project(np.asarray(route.position(0.0, 0.0)))[0])
    # In its own lane over the whole horizon, at its speed along the road (10 m/s at l = 3.5
    # inside the bend is 10.4 m/s of the reference line's s).
    assert np.abs(tracks["l"][0] - 3.5).max() < 0.1
    ds = np.diff(tracks["s"][0]) / PLAN_DT
    assert np.all((ds > -10.5) & (ds < -9.9)), ds
    assert tracks["s"][0, 0] == pytest.approx(s0 + s_actor, abs=0.2)


def _straight_track(obs: Observation) -> tuple[dict, bool]:
    """The expert's tracks for obs, and whether the first actor's row is the plain route
    projection of its predicted (straight, world-frame) track."""
    frame = RouteFrame(obs.route)
    tracks = ExpertPlanner()._actor_tracks(obs, frame)
    world = obs.ground_truth.predicted_xy[0] @ obs.ego2world[:2, :2].T + obs.ego2world[:2, 3]
    s, l = frame.project(world)
    same = np.allclose(tracks["s"][0, 1:], s, atol=1e-6) and np.allclose(tracks["l"][0, 1:], l, atol=1e-6)
    return tracks, bool(same)


def test_road_following_changes_nothing_on_a_straight_road():
    route = make_straight().routes["straight"]
    assert _straight_track(_oncoming_observation(route, 0.0, 80.0, 3.5, 10.0))[1]


@pytest.mark.parametrize("s_actor", [60.0, 90.0, 120.0])
def test_the_expert_cruises_in_lane_past_an_oncoming_bus_in_a_bend(s_actor):
    route = make_curve().routes["straight"]
    expert = ExpertPlanner()
    expert.plan(_oncoming_observation(route, 0.0, s_actor, 3.5, 10.0))
    assert expert.last_choice["target_l"] == 0.0
    assert expert.last_choice["option"] == 0          # tracks the cruise speed: no braking


def test_closed_loop_curve_with_an_oncoming_bus_no_swerve_no_collision():
    campaign = parse_campaign(CURVE_ONCOMING_BUS, "curve_oncoming_bus.yaml")
    jobs = plan_jobs(campaign)
    assert len(jobs) == 3
    for job in jobs:
        row = execute_run(campaign, job, RunOptions(keep_trajectory=False))
        assert row["status"] == "ok", row["error"]
        assert not row["collided"] and not row["offroad"], job
        assert row["max_lateral_offset_m"] < 0.5, (job, row["max_lateral_offset_m"])   # kept its lane
        # did not brake: it drove as far as no_action (its own progress is 1 by definition)
        cruise = row["distance_m"] / row["ref_distance_m"]
        assert cruise == pytest.approx(1.0, abs=0.1), (job, cruise)


# ---------------------------------------------------------------- turning and slowing actors
# The side-left-turn-across case (campaigns/ncap.yaml): an oncoming car slows and turns left
# across the ego's path. Its velocity kept (a straight line 13 deg off its lane at 5 m/s)
# seemed to leave the ego's outer lane free, so the expert swerved into the arm the car
# turned into. The expert now reads each actor's yaw rate (against the road's heading) and
# acceleration from its last observations and keeps clear of the turn and the slowing.

def _turning_car_observation(t: float, yaw_rate: float, accel: float, v0: float = 7.0,
                             ego_s: float = 0.0) -> Observation:
    """Straight world; the ego on the reference line at ego_s; an oncoming car that left
    (s, l) = (50, 3.5) at t = 0 heading against the route at v0, turning at yaw_rate (rad/s,
    > 0: its left, towards the ego's outer lane) and changing speed at accel, seen at t."""
    route = make_straight().routes["straight"]
    e2w = ego_on_route(route, ego_s)
    yaw = route.heading_at(ego_s)
    ego_xy, rot = e2w[:2, 3], e2w[:2, :2]
    # Closed-form motion, integrated finely: heading psi(t), speed v(t).
    tt = np.linspace(0.0, t, 200) if t > 0 else np.zeros(1)
    psi = yaw + np.pi + yaw_rate * tt
    v = v0 + accel * tt
    vel = v[:, None] * np.stack([np.cos(psi), np.sin(psi)], axis=1)
    xy = np.asarray(route.position(50.0, 3.5)) + (np.trapezoid(vel, tt, axis=0) if t > 0 else 0.0)
    vel_now = vel[-1]
    steps = PLAN_DT * np.arange(1, T_MOT + 1)
    pred = ((xy[None] + vel_now[None] * steps[:, None]) - ego_xy) @ rot
    centre = (xy - ego_xy) @ rot
    box = [centre[0], centre[1], 0.75, 4.5, 1.9, 1.5, psi[-1] - yaw]
    gt = GroundTruth(boxes=np.array([box]), classes=["car"], velocities=(vel_now @ rot)[None],
                     ids=np.array([7]), is_target=np.array([True]), predicted_xy=pred[None])
    ego = EgoState(speed=11.0, velocity=np.array([11.0, 0.0]), acceleration=np.zeros(2),
                   yaw_rate=0.0, canbus=np.zeros(16))
    return Observation(timestamp=t, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                       route=route_ahead(route, ego_s), command=Command.STRAIGHT, ground_truth=gt)


def test_a_turning_slowing_car_is_predicted_to_turn_across_the_ego_lane():
    expert = ExpertPlanner()
    for t in (0.0, 0.5, 1.0, 1.5):
        obs = _turning_car_observation(t, yaw_rate=0.4, accel=-1.0)
        expert.plan(obs)
    frame = RouteFrame(obs.route)
    yaw_rate, accel = expert._manoeuvre(7, frame)
    assert yaw_rate == pytest.approx(0.4, abs=0.01) and accel == pytest.approx(-1.0, abs=0.05)
    tracks = expert._actor_tracks(obs, frame)
    assert list(tracks["actor"]) == [0, 0, 0]             # velocity kept, turning, turning and slowing
    assert list(tracks["likely"]) == [False, True, True]  # a car seen turning likely goes on turning
    turning = tracks["l"][1]
    assert turning.min() < -3.5                           # across the ego's lane into its outer one
    assert turning[4] < tracks["l"][0][4] - 1.0           # sooner than on its straight line
    # The turn ends across the road (into the crossing arm), not in a U-turn.
    ds_end = np.diff(tracks["s"][1])[-1] / PLAN_DT
    assert abs(ds_end) < 0.5, tracks["s"][1]
    # Slowing to a standstill within the horizon: it stops where it is then.
    assert np.ptp(tracks["s"][2][-2:]) < 0.05 and np.ptp(tracks["l"][2][-2:]) < 0.05


def _tracks_of_a_car_turning_at(yaw_rate: float, config: ExpertConfig | None = None) -> dict:
    """The expert's tracks of the oncoming car of _turning_car_observation turning at
    yaw_rate (rad/s) at a kept 5 m/s, seen at 0 and 0.5 s."""
    expert = ExpertPlanner(config)
    for t in (0.0, 0.5):
        obs = _turning_car_observation(t, yaw_rate=yaw_rate, accel=0.0, v0=5.0)
        expert.plan(obs)
    return expert._actor_tracks(obs, RouteFrame(obs.route))


def test_an_oncoming_car_turning_fast_at_a_kept_speed_may_go_on_turning():
    """A car turning across the ego's path without slowing first (val-0099) turns much
    faster than a lane change: beside its straight line, it may go on turning across the
    ego's lane (row 1, likely). A slower turn at a kept speed (a drift, a lane change)
    adds no turn."""
    no_turn = ExpertConfig(turn_yaw_rate=np.inf)
    fast = _tracks_of_a_car_turning_at(0.7)
    assert len(fast["actor"]) == len(_tracks_of_a_car_turning_at(0.7, no_turn)["actor"]) + 1
    assert fast["likely"][1] and fast["l"][1].min() < -3.5   # likely, across the ego's lane
    slow = _tracks_of_a_car_turning_at(0.3)
    assert len(slow["actor"]) == len(_tracks_of_a_car_turning_at(0.3, no_turn)["actor"])


JUNCTION_TURN_ACROSS = """\
name: val-side
seed: 1000000
runs_per_scenario: 2
duration_s: 9
planner: {name: expert}
controller: {name: mpc}
scenarios:
  - id: val-0099-side-turn_across-junction
    type: side
    world: {layout: junction, lanes: 2, lane_width_m: 3.4, junction_angle_deg: 105.0, length_m: 300.0}
    ego: {speed_mps: 10.073}
    actors:
    - kind: car
      target: true
      waypoints:
      - [0.0, 88.857, 3.4]
      - [4.265, 66.631, 3.4]
      - [4.406, 65.901, 3.361]
      - [4.546, 65.179, 3.243]
      - [4.686, 64.474, 3.048]
      - [4.827, 63.794, 2.779]
      - [4.967, 63.147, 2.438]
      - [5.107, 62.54, 2.029]
      - [5.248, 61.981, 1.557]
      - [5.388, 61.476, 1.028]
      - [5.529, 61.031, 0.448]
      - [5.669, 60.651, -0.177]
      - [5.809, 60.34, -0.839]
      - [5.95, 60.102, -1.531]
      - [6.09, 59.94, -2.244]
      - [6.23, 59.856, -2.97]
      - [6.371, 59.85, -3.702]
      - [6.511, 59.923, -4.43]
      - [6.652, 60.074, -5.145]
      - [32.0, 94.261, -132.733]
      jitter: {s_m: 1.0, time_s: 0.25}
    - kind: truck
      waypoints:
      - [0.0, 149.367, 6.8]
      - [20.206, -99.499, 6.8]
    - kind: car
      waypoints:
      - [0.0, 192.403, 6.8]
      - [23.7, -99.5, 6.8]
    - kind: car
      waypoints:
      - [0.0, 160.471, -6.053]
      yaw_deg: -3.339
    - kind: pedestrian
      waypoints:
      - [0.0, 92.821, 10.0]
      - [32.0, 141.644, 10.0]
    - kind: cyclist
      waypoints:
      - [0.0, 41.761, -4.05]
      - [32.0, 164.972, -4.05]
    - kind: car
      waypoints:
      - [0.0, 65.028, -10.496]
      - [20.322, 12.129, 186.924]
"""


@pytest.mark.parametrize("run_index", [0, 1])
def test_closed_loop_a_car_turning_across_without_slowing_is_let_past(tmp_path, run_index):
    """val-0099 (the validation suite): read as keeping its heading, the car turning across
    at 5.2 m/s was avoided by swerving right, into where it was going (run 0). In run 1 the
    plan comes 0.3 s into the turn, at 0.3 rad/s: read as a drift into the ego's lane, the
    car was avoided in the outer lane it was turning into; where a road opens off the ego's
    right, such a turn is a turn across (turn_onset_yaw_rate), and it may get tighter
    (across_turn_radius)."""
    row = _first_run(tmp_path, JUNCTION_TURN_ACROSS, run_index)
    assert not row["collided"] and not row["offroad"]


def _start_observation(tmp_path, world: str, route: str = "straight"):
    """The privileged observation at t = 0 of an empty scenario on `world` (a preset or a
    flow mapping), with its route frame and the expert's road boundaries."""
    from campaigns.planners.lanes import road_lanes
    from campaigns.runner import draw_jitter, start_simulation
    path = tmp_path / "w.yaml"
    path.write_text(f"""name: w\nseed: 0\nruns_per_scenario: 1\nduration_s: 4\nplanner: {{name: expert}}
controller: {{name: mpc}}\nscenarios:\n  - {{id: empty, type: control, world: {world},
      ego: {{speed_mps: 10, route: {route}}}, actors: []}}\n""")
    campaign = parse_campaign(path.read_text(), str(path))
    sc = campaign.scenarios[0]
    obs = start_simulation(campaign, sc, draw_jitter(sc, 0, 0), True, False).observe(0, 0.0)
    frame = RouteFrame(obs.route)
    expert = ExpertPlanner()
    s0 = float(frame.project(obs.ego2world[:2, 3])[0])

    def opens(ahead_m: float) -> bool:
        return expert._road_opens_right(frame, s0 + ahead_m, road_lanes(obs), expert._boundaries(obs),
                                        obs.ego2world)
    return opens


@pytest.mark.parametrize("world, opens_at", [
    ("straight", []),
    ("junction", [50.0, 60.0]),                                           # the junction: 60 m ahead
    ("{layout: t_junction, direction: left}", []),                        # its side road: on the left
    ("{layout: t_junction, direction: right}", [50.0, 60.0]),
])
def test_a_road_opens_off_the_ego_right_only_at_a_junction_arm(tmp_path, world, opens_at):
    opens = _start_observation(tmp_path, world)
    for ahead in (20.0, 35.0, 50.0, 60.0):
        assert opens(ahead) == (ahead in opens_at), (world, ahead)
    assert not opens(62.0 if world == "straight" else 80.0)              # beyond the map's crop: unknown


def test_a_car_at_constant_velocity_has_no_manoeuvre_rows():
    expert = ExpertPlanner()
    for t in (0.0, 0.5, 1.0, 1.5):
        obs = _turning_car_observation(t, yaw_rate=0.0, accel=0.0)
        expert.plan(obs)
    tracks = expert._actor_tracks(obs, RouteFrame(obs.route))
    assert len(tracks["s"]) == 1 and tracks["likely"].all()


def test_turning_at_a_kept_speed_is_a_lane_change_that_ends_in_the_lane_it_enters():
    """frontal-overtaker (ncap.yaml): an overtaking car veers into the ego's lane at 11 m/s
    and straightens there. Predicted to turn on across the road, it made the expert stop in
    its lane, where the car hit it; predicted on its straight line (velocity kept) across
    every lane, the escape into the ego's outer lane looked blocked too, and the expert
    stopped in 2 of 10 runs. Likely: it ends in the ego's lane; less likely: it goes on."""
    expert = ExpertPlanner()
    for t in (0.0, 0.5, 1.0, 1.5):
        obs = _turning_car_observation(t, yaw_rate=0.1, accel=0.0, v0=11.0)
        expert.plan(obs)
    tracks = expert._actor_tracks(obs, RouteFrame(obs.route))
    assert list(tracks["actor"]) == [0, 0] and list(tracks["likely"]) == [False, True]
    straight_on, lane_change = tracks["l"]
    assert straight_on[0] == lane_change[0] and 1.5 < lane_change[0] < 3.0   # on its way over
    assert straight_on.min() < -3.5                      # its straight line: into the outer lane
    assert lane_change.min() == pytest.approx(0.0, abs=1e-9) and lane_change[-1] == pytest.approx(0.0)


def _first_run(tmp_path, campaign_text: str, run_index: int = 0) -> dict:
    """The row of run run_index (default 0) of the campaign file's first scenario, checked
    to have run."""
    path = tmp_path / "c.yaml"
    path.write_text(campaign_text)
    campaign = parse_campaign(path.read_text(), str(path))
    job = next(j for j in plan_jobs(campaign.with_overrides(runs=run_index + 1)) if j.run_index == run_index)
    row = execute_run(campaign, job, RunOptions(keep_trajectory=False))
    assert row["status"] == "ok", row["error"]
    return row


def _lane_change_ends(l_now: float, rate: float, past_l: float | None) -> float:
    """Where _lane_changes predicts a car at l_now moving across the road at `rate` (m/s)
    to end, on two lanes of 3.6 m per direction, given its offset past_l of 1.5 s ago."""
    from bridgead.interface import RoadLanes
    l = (l_now + rate * PLAN_DT * np.arange(T_MOT + 1))[None]              # (1, K)
    past = None if past_l is None else np.array([past_l])
    out = ExpertPlanner()._lane_changes(l, np.zeros_like(l), np.array([True]), 1,
                                        RoadLanes(lanes=2, lane_width=3.6), past)
    assert len(out) == 1
    return float(out[0][1][-1])


def test_a_car_drifting_a_little_past_the_ego_lanes_centre_is_settling_into_it():
    """vfr-0012 (a validation draw, below): a bus drifting in from the oncoming lane comes to
    rest 0.1-0.7 m past the ego lane's centre. Read 0.1 m past it as going on into the next
    lane, it was predicted into the outer lane the expert had moved to, which then turned
    back across the bus's path into it."""
    assert _lane_change_ends(-0.1, -1.6, past_l=2.3) == pytest.approx(0.0)      # crossed it: settles
    assert _lane_change_ends(-0.1, -1.6, past_l=None) == pytest.approx(-3.6)    # no past: the next one
    assert _lane_change_ends(-1.0, -1.6, past_l=1.4) == pytest.approx(-3.6)     # well past it: going on


def test_the_lane_a_car_leaves_is_not_the_one_it_settles_into():
    """A car drawn 0.15 m left of its lane's centre pulls out to the right: the centre it
    passes on its way out is where it came from (val-0020: read as settling there, the
    expert saw the overtaker half a second late, and its swerve failed comfort)."""
    assert _lane_change_ends(3.2, -1.6, past_l=3.75) == pytest.approx(0.0)


def test_an_actor_through_the_junction_the_route_turns_off_at_follows_the_road():
    """vfr-0003 (a validation draw): a truck through the junction the ego turns off at,
    drifting into the ego's lane on its approach road. The turn is behind the truck, so the
    road ahead of it is the ego's: read on its straight line, it was predicted to cross the
    ego's lane and leave it, and the expert stopped in its path."""
    from worlds.layouts import make_junction
    route = make_junction().routes["right"]                    # turns right at s = 60 m
    frame = RouteFrame(route_ahead(route, 0.0))
    s_past_turn = 45.0 - 5.0 * PLAN_DT * np.arange(T_MOT + 1)   # oncoming at 5 m/s from s = 45 m
    s_into_turn = 20.0 + 9.0 * PLAN_DT * np.arange(T_MOT + 1)   # along the route towards the turn
    follows = ExpertPlanner()._no_turn_within(frame, np.stack([s_past_turn, s_into_turn]))
    assert list(follows) == [True, False]



def _drifting_on_the_road_straight_on(ahead_m: float, lat_m: float, lat_speed: float,
                                      speed: float = 6.0) -> Observation:
    """The ego at the start of the junction's left-turn route (it turns off at s = 60 m), and
    a car oncoming on the road that goes straight on there, ahead_m along it and lat_m left
    of the route's line, moving across at lat_speed (m/s, left positive), its velocity kept."""
    from worlds.layouts import make_junction
    route = make_junction().routes["left"]
    e2w = ego_on_route(route, 0.0)
    ego_xy, rot = e2w[:2, 3], e2w[:2, :2]
    along = rot[:, 0]                                                     # world, the approach's axis
    xy = ego_xy + ahead_m * along + lat_m * rot[:, 1]
    vel = -speed * along + lat_speed * rot[:, 1]                          # world
    yaw_a = float(np.arctan2(vel[1], vel[0]))
    steps = PLAN_DT * np.arange(1, T_MOT + 1)
    pred = ((xy[None] + vel[None] * steps[:, None]) - ego_xy) @ rot      # ego frame (T_MOT, 2)
    centre = (xy - ego_xy) @ rot
    box = [centre[0], centre[1], 0.8, 4.5, 1.9, 1.6, yaw_a - route.heading_at(0.0)]
    gt = GroundTruth(boxes=np.array([box]), classes=["car"], velocities=(vel @ rot)[None],
                     ids=np.array([1]), is_target=np.array([True]), predicted_xy=pred[None])
    ego = EgoState(speed=7.0, velocity=np.array([7.0, 0.0]), acceleration=np.zeros(2),
                   yaw_rate=0.0, canbus=np.zeros(16))
    return Observation(timestamp=0.0, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                       route=route_ahead(route, 0.0), command=Command.LEFT, ground_truth=gt)


def test_a_car_drifting_in_ahead_of_a_junction_turn_ends_in_the_ego_lane():
    """vfr-0026 (a validation draw): ahead of the junction the route turns left at, an
    oncoming car on the road straight on drifts from its lane into the ego's. Its straight
    line laid into the route's turn swept across every lane; read on the road it is on, it
    ends in the ego's lane (a likely track), and going on across becomes the less likely one."""
    obs = _drifting_on_the_road_straight_on(50.0, 3.0, -1.5)
    frame = RouteFrame(obs.route)
    tracks = ExpertPlanner()._actor_tracks(obs, frame)
    assert not tracks["likely"][0]                                        # its straight line
    likely = np.flatnonzero(tracks["likely"] & (tracks["actor"] == 0))
    assert likely.size == 1
    row = likely[0]
    assert tracks["l"][row, -1] == pytest.approx(0.0, abs=0.05)           # settled in the ego's lane
    assert tracks["s"][row, -1] < 50.0                                    # on the approach, before the turn
    assert np.all(np.diff(tracks["s"][row]) < 0)                          # coming towards the ego


def test_a_car_keeping_its_lane_on_the_road_straight_on_changes_lanes_in_no_track():
    """The same car keeping its lane: its own track only (no lane change read into it)."""
    obs = _drifting_on_the_road_straight_on(50.0, 3.5, 0.0)
    tracks = ExpertPlanner()._actor_tracks(obs, RouteFrame(obs.route))
    assert list(tracks["actor"]) == [0] and tracks["likely"][0]


# The campaign of the 60-scenario frontal validation draw (docs/experiments.md, fifth
# pass): its draws replayed one at a time, each with its own seeds.
FRONTAL_DRAW = """\
name: val-frontal
seed: 1400000
runs_per_scenario: 1
duration_s: 9
planner: {name: expert}
controller: {name: mpc}
scenarios:
"""


JUNCTION_LEFT_DRIFT_IN = FRONTAL_DRAW + """\
  - id: vfr-0026-frontal-drift_in-junction-left
    type: frontal
    world: {layout: junction, lanes: 1, lane_width_m: 3.55, junction_angle_deg: 113.0, length_m: 300.0}
    ego: {speed_mps: 6.764, route: left}
    actors:
      - kind: car
        target: true
        waypoints: [[0.0, 52.014, 3.55], [0.594, 49.476, 3.55], [3.125, 39.323, -0.197],
                    [32.0, -84.137, -0.197]]
        jitter: {s_m: 5.0, l_m: 0.3}
"""


def test_closed_loop_a_car_drifting_in_ahead_of_a_left_turn_is_passed(tmp_path):
    """vfr-0026: predicted to cross the ego's lane and leave the road, the car was let past
    by braking in its path (a collision at 4.3 m/s); read on the road straight on, it is
    passed in the lane it left (a one-lane road: no other way past)."""
    row = _first_run(tmp_path, JUNCTION_LEFT_DRIFT_IN)
    assert not row["collided"] and not row["offroad"]


S_BEND_DRIFT_IN = FRONTAL_DRAW + """\
  - id: vfr-0012-frontal-drift_in-s_bend
    type: frontal
    world: {layout: s_bend, radius_m: 147.0, direction: left, lanes: 2, lane_width_m: 3.6,
            length_m: 410.9070600388498}
    ego: {speed_mps: 10.528}
    actors:
      - kind: bus
        target: true
        waypoints: [[0.0, 104.894, 3.6], [2.02, 95.104, 3.6], [4.513, 83.701, -0.385],
                    [32.0, -49.482, -0.385]]
        jitter: {s_m: 5.0, l_m: 0.3}
"""


def test_closed_loop_a_bus_drifting_into_the_ego_lane_is_passed_on_the_outer_lane(tmp_path):
    row = _first_run(tmp_path, S_BEND_DRIFT_IN)
    assert not row["collided"] and not row["offroad"] and row["oncoming_time_s"] == 0.0


STRAIGHT_TRUCK_DRIFT_IN = FRONTAL_DRAW + """\
  - id: vfr-0054-frontal-drift_in-straight
    type: frontal
    world: {layout: straight, lanes: 1, lane_width_m: 3.15, length_m: 300.0}
    ego: {speed_mps: 14.026}
    actors:
      - kind: truck
        target: true
        waypoints: [[0.0, 149.882, 3.15], [2.656, 126.744, 3.15], [5.349, 103.446, 0.307],
                    [28.067, -94.5, 0.307]]
        jitter: {s_m: 5.0, l_m: 0.3}
"""


def test_closed_loop_a_pass_short_of_the_margin_beats_braking_into_the_truck(tmp_path):
    """vfr-0054 (a validation draw): on a one-lane road a truck drifts into the ego's lane,
    and the ego takes the lane it left. Passing it there keeps 0.48 m where 0.5 m is asked:
    read as a collision like any other, the fallback steered back across the truck's path."""
    row = _first_run(tmp_path, STRAIGHT_TRUCK_DRIFT_IN)
    assert not row["collided"] and not row["offroad"]


def test_a_way_back_leaves_the_oncoming_lane_smoothly_once_past():
    from campaigns.planners.expert import _lateral_path, _quintic
    s = np.linspace(0.0, 120.0, 1201)
    out = _lateral_path(s, 0.0, 0.0, 0.0, 3.5, 30.0, 0.0, back=(50.0, 0.0, 25.0))
    np.testing.assert_allclose(out[s <= 50.0], _quintic(s[s <= 50.0], 0.0, 0.0, 0.0, 3.5, 30.0))
    assert out[(s >= 30.0) & (s <= 50.0)] == pytest.approx(3.5)          # holds the lane it passes in
    assert out[s >= 75.0] == pytest.approx(0.0)                            # back in its own lane
    assert np.abs(np.diff(out, 2)).max() < 1e-3                            # no kink where it turns back


ONE_LANE_PASS_BEFORE_THE_BUS = FRONTAL_DRAW + """\
  - id: vfr-0042-frontal-in_lane-straight
    type: frontal
    world: {layout: straight, lanes: 1, lane_width_m: 3.35, length_m: 300.0}
    ego: {speed_mps: 9.861}
    actors:
      - kind: car
        target: true
        waypoints: [[0.0, 72.407, -0.212], [19.704, -94.499, -0.212]]
        jitter: {s_m: 5.0, l_m: 0.3}
      - kind: bus
        waypoints: [[0.0, 121.539, 3.35], [20.633, -99.499, 3.35]]
      - kind: motorcycle
        waypoints: [[0.0, 266.387, 3.35], [32.0, -76.425, 3.35]]
"""


def test_closed_loop_a_pass_through_the_oncoming_lane_returns_before_the_bus(tmp_path):
    """vfr-0042 (a validation draw): on a one-lane road a car comes at the ego in its lane, a
    bus 50 m behind it in the oncoming lane. Held to the end of the 6 s horizon, every pass
    through the oncoming lane met the bus: the expert stopped on the centre line, where the
    car hit it. A pass that comes back once past the car is clear."""
    row = _first_run(tmp_path, ONE_LANE_PASS_BEFORE_THE_BUS)
    assert not row["collided"] and not row["offroad"]


def test_a_car_keeping_its_lane_has_no_lane_change_row():
    expert = ExpertPlanner()
    obs = _turning_car_observation(0.0, yaw_rate=0.0, accel=0.0, v0=11.0)
    tracks = expert._actor_tracks(obs, RouteFrame(obs.route))
    assert list(tracks["likely"]) == [True]


def test_a_crossing_pedestrian_is_let_across_by_slowing_not_by_the_oncoming_lane():
    """val-0005 (generated-val.yaml, generator v1): a pedestrian crosses from the right ahead
    at 2 m/s from behind a truck parked in the outer lane. Every in-lane option braked to a
    standstill (constant decelerations), which cost more than a detour over the centre line,
    so the expert swerved into the oncoming lane, towards where the pedestrian was walking.
    Holding a lower speed lets it cross."""
    route = make_straight().routes["straight"]
    e2w = ego_on_route(route, 0.0)
    ped_xy = np.asarray(route.position(27.0, -5.9))
    vel = np.array([0.95, 1.75])                          # 2 m/s, 29 deg off square, leftwards
    steps = PLAN_DT * np.arange(1, T_MOT + 1)
    pred = (ped_xy[None] + vel[None] * steps[:, None]) - e2w[:2, 3]
    # ... stepping out from behind a truck parked in the outer lane
    truck = [19.7, -3.7, 1.5, 8.0, 2.5, 3.0, 0.0]
    gt = GroundTruth(boxes=np.array([[ped_xy[0] - e2w[0, 3], ped_xy[1], 0.9, 0.6, 0.6, 1.8, 1.07], truck]),
                     classes=["pedestrian", "truck"], velocities=np.stack([vel, np.zeros(2)]),
                     ids=np.array([3, 4]), is_target=np.array([True, False]),
                     predicted_xy=np.stack([pred, np.repeat([truck[:2]], T_MOT, axis=0)]))
    ego = EgoState(speed=8.0, velocity=np.array([8.0, 0.0]), acceleration=np.zeros(2), yaw_rate=0.0,
                   canbus=np.zeros(16))
    obs = Observation(timestamp=0.0, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                      route=route_ahead(route, 0.0), command=Command.STRAIGHT, ground_truth=gt)
    expert = ExpertPlanner()
    expert.plan(obs)
    choice = expert.last_choice
    dec, floor, _, _ = expert._options(8.0)
    assert choice["target_l"] == 0.0                     # stays in its lane
    assert floor[choice["option"]] > 0.0                 # slows to a speed it keeps, no stop
    assert dec[choice["option"]] <= 3.0


def test_a_vehicle_starting_off_reads_no_heading_flip():
    """A standing actor reports its spawn yaw (worlds.actors: flipped by pi on the moving
    one, for an actor placed facing the other way); only moving samples are read."""
    expert = ExpertPlanner()
    standing = _turning_car_observation(0.0, 0.0, 0.0, v0=0.0)
    standing.ground_truth.boxes[0, 6] += np.pi
    expert.plan(standing)
    expert.plan(_turning_car_observation(0.5, 0.0, 0.0, v0=2.0))
    frame = RouteFrame(standing.route)
    # One moving sample: no heading is read (no turn), only the speed it set off to.
    yaw_rate, accel = expert._manoeuvre(7, frame)
    assert yaw_rate == 0.0 and accel > 0.0
    obs = _turning_car_observation(1.0, 0.0, 0.0, v0=2.0)
    expert.plan(obs)
    yaw_rate, _ = expert._manoeuvre(7, frame)
    assert abs(yaw_rate) < 0.01


def test_following_a_bend_is_no_turn():
    """An oncoming bus through the curve world's bend turns with the road: its heading
    against the road's does not change, so it keeps its lane in the prediction."""
    route = make_curve().routes["straight"]
    expert = ExpertPlanner()
    for k in range(4):   # 10 m/s along the bend, from s = 120 m
        obs = _oncoming_observation(route, 0.0, 120.0 - 5.0 * k, 3.5, 10.0)
        obs.timestamp = 0.5 * k
        expert.plan(obs)
    yaw_rate, _ = expert._manoeuvre(1, RouteFrame(obs.route))
    assert abs(yaw_rate) < ExpertPlanner().cfg.min_yaw_rate
    tracks = expert._actor_tracks(obs, RouteFrame(obs.route))
    assert len(tracks["s"]) == 1 and np.abs(tracks["l"][0] - 3.5).max() < 0.1


def expert_rows_without_collision(scenario_ids: tuple[str, ...], runs: int = 1):
    """(job, row) of the expert's closed-loop runs of these ncap.yaml scenarios, each checked
    to be ok, without collision and on the road."""
    campaign = parse_campaign(NCAP.read_text(), str(NCAP))
    scenarios = [s for s in campaign.scenarios if s.id in scenario_ids]
    assert len(scenarios) == len(scenario_ids), scenario_ids
    campaign = campaign.with_overrides(planner="expert", runs=runs)
    campaign = campaign.model_copy(update={"scenarios": scenarios})
    for job in plan_jobs(campaign):
        row = execute_run(campaign, job, RunOptions(keep_trajectory=False))
        assert row["status"] == "ok", row["error"]
        assert not row["collided"] and not row["offroad"], job
        yield job, row


def test_closed_loop_an_oncoming_car_turning_left_across_is_avoided():
    assert len(list(expert_rows_without_collision(("side-left-turn-across",), runs=3))) == 3


# ---------------------------------------------------------------- speed through turns
# The junction turns (15 m left, 12 m right radius): the speed limit v^2 kappa <= max_lat_accel
# was planned, but the cruise option tracked the limit at the car's own station with a
# proportional gain, so it lagged it and entered the turn at 7.1-7.2 m/s instead of 6.7 / 6.0
# (4.0-4.8 m/s^2 planned, 3.9-4.9 driven, beyond nuPlan's comfort bound 4.89 with the jerk).

@pytest.mark.parametrize("route_name", ["left", "right"])
def test_the_cruise_option_meets_the_turn_speed_limit(route_name):
    from worlds.layouts import make_junction
    frame = RouteFrame(route_ahead(make_junction().routes[route_name], 0.0))
    expert = ExpertPlanner()
    limit = expert._speed_limit(frame, 0.0, 8.0)
    heading = np.unwrap(frame.heading(frame.s[:-1] + 1e-6))
    kappa = np.abs(np.gradient(heading, limit[0]))
    s, v, a, lat = 0.0, 8.0, 0.0, []
    for _ in range(150):   # replanned every 0.1 s, the car driving option 0 exactly
        prof = expert._profiles(v, 8.0, limit, s, a)[0]
        ds = prof[1]
        v_new = 2 * ds / expert.cfg.dt - v
        a = (v_new - v) / expert.cfg.dt
        s, v = s + ds, v_new
        lat.append(v * v * float(np.interp(s, limit[0], kappa)))
    assert max(lat) <= expert.cfg.max_lat_accel * 1.12, max(lat)   # 4.0 / 4.8 before


def test_the_cruise_option_changes_its_acceleration_gradually():
    expert = ExpertPlanner()
    c = expert.cfg
    s = expert._profiles(8.0, 12.0, None, 0.0, a0=-0.5)[0]
    acc = np.diff(s, 2) / c.dt**2
    assert acc[0] == pytest.approx(-0.5 + c.cruise_jerk * c.dt, abs=0.15)   # from braking, not a snap
    assert np.abs(np.diff(acc)).max() <= c.cruise_jerk * c.dt + 1e-6
    assert acc.max() == pytest.approx(c.max_accel, abs=0.05)


def test_closed_loop_junction_turns_stay_comfortable():
    for job, row in expert_rows_without_collision(("control-junction-left", "control-junction-right")):
        assert row["comfort_max_abs_lat_accel_mps2"] < 4.0, (job, row["comfort_max_abs_lat_accel_mps2"])
        assert row["ds_comfort"] == 1.0, job


# ---------------------------------------------------------------- passing a stopped car
# stationary-car-yawed / -junction: a stopped car yawed across the lane line pokes 0.4-0.6 m
# into the outer lane; the outer lane's centre left 0.3-0.45 m beside it (below lat_margin),
# so the only clear path without a stop was the oncoming lane, driven for 3.8 s. The outer
# lane's kerb side (l = -4.1) leaves 0.9-1.1 m: a careful driver passes there.

def _stopped_car_observation(l_car: float, yaw_deg: float, s_car: float = 40.0) -> Observation:
    route = make_straight().routes["straight"]
    e2w = ego_on_route(route, 0.0)
    centre = (np.asarray(route.position(s_car, l_car)) - e2w[:2, 3]) @ e2w[:2, :2]
    box = [centre[0], centre[1], 0.75, 4.5, 1.9, 1.5, np.radians(yaw_deg)]
    pred = np.repeat(centre[None], T_MOT, axis=0)
    gt = GroundTruth(boxes=np.array([box]), classes=["car"], velocities=np.zeros((1, 2)),
                     ids=np.array([3]), is_target=np.array([True]), predicted_xy=pred[None])
    ego = EgoState(speed=10.0, velocity=np.array([10.0, 0.0]), acceleration=np.zeros(2),
                   yaw_rate=0.0, canbus=np.zeros(16))
    return Observation(timestamp=0.0, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                       route=route_ahead(route, 0.0), command=Command.STRAIGHT, ground_truth=gt)


@pytest.mark.parametrize(("l_car", "yaw_deg"), [(-0.1, 35.0), (-0.37, -30.0), (0.0, 0.0)])
def test_a_stopped_car_is_passed_on_the_outer_lane_when_it_is_free(l_car, yaw_deg):
    expert = ExpertPlanner()
    expert.plan(_stopped_car_observation(l_car, yaw_deg))
    assert expert.last_choice["target_l"] < -1.75, expert.last_choice   # not the oncoming lane
    assert expert.last_choice["option"] == 0                             # without braking


def test_closed_loop_the_yawed_stopped_car_is_passed_without_the_oncoming_lane():
    for job, row in expert_rows_without_collision(("stationary-car-yawed", "stationary-car-junction")):
        assert row["oncoming_time_s"] == 0.0, (job, row["oncoming_time_s"])


def test_a_replanned_lateral_profile_keeps_the_previous_plans_slope_and_curvature():
    """Mid-manoeuvre, the new quintic starts with the old one's slope and curvature, so the
    lateral acceleration does not step at each plan (the passengers' lateral jerk)."""
    from campaigns.planners.expert import _quintic

    route = make_straight().routes["straight"]
    frame = RouteFrame(route_ahead(route, 0.0))
    expert = ExpertPlanner()
    expert._prev_lateral = (np.array([0.0, 0.0]), 0.0, 0.0, -3.5, 40.0, 0.0, None)   # to -3.5 over 40 m
    s_anchor = float(frame.project(np.array([0.0, 0.0]))[0])
    s_now = s_anchor + 12.0
    slope, curvature = expert._previous_slope(frame, s_now)
    h = 1e-3
    old = _quintic(np.array([s_now - h, s_now, s_now + h]), s_anchor, 0.0, 0.0, -3.5, 40.0)
    assert slope == pytest.approx((old[2] - old[0]) / (2 * h), abs=1e-3)
    assert curvature == pytest.approx((old[2] - 2 * old[1] + old[0]) / h**2, rel=0.02)
    assert curvature < -1e-3                                    # still bending towards the target
    # A new profile from here (another target) starts with the same slope and curvature.
    new = _quintic(np.array([s_now, s_now + h, s_now + 2 * h]), s_now, old[1], slope, 0.0, 30.0, curvature)
    assert (new[2] - 2 * new[1] + new[0]) / h**2 == pytest.approx(curvature, rel=0.02)
    # On a way back (to 0 over 30 m from 50 m past the anchor) it is the way back's slope.
    expert._prev_lateral = (np.array([0.0, 0.0]), 0.0, 0.0, 3.5, 40.0, 0.0, (50.0, 0.0, 30.0))
    slope, _ = expert._previous_slope(frame, s_anchor + 65.0)
    at = np.array([s_anchor + 65.0 - h, s_anchor + 65.0 + h])
    back = _quintic(at, s_anchor + 50.0, 3.5, 0.0, 0.0, 30.0)
    assert slope == pytest.approx((back[1] - back[0]) / (2 * h), abs=1e-3) and slope < -0.05


def test_a_standing_car_is_passed_with_just_the_margin_beside_it():
    """Lateral targets beside a standing actor's edges (ego half width + lat_margin + 0.1 m),
    where they lie between the lane targets; a moving actor gives none."""
    expert = ExpertPlanner()
    c = expert.cfg
    k = T_MOT + 1
    tracks = {"s": np.full((2, k), 20.0), "l": np.full((2, k), 0.5), "across": np.full((2, k), 1.2),
              "v_along": np.zeros((2, k)), "likely": np.array([True, True]), "unlikely_cost": np.zeros(2)}
    tracks["v_along"][1] = 8.0                                   # the second one drives
    tracks["s"][1] = 20.0 + 8.0 * PLAN_DT * np.arange(k)
    lane_offsets = (0.0, -3.5, 3.5, -4.1)                       # the presets' lane targets
    offsets = expert._passing_offsets(tracks, 0.0, lane_offsets)
    half = c.ego_width / 2 + c.lat_margin + 0.1
    assert offsets == pytest.approx([0.5 + 1.2 + half, 0.5 - 1.2 - half])
    behind = dict(tracks, s=np.full((2, k), -10.0))
    assert expert._passing_offsets(behind, 0.0, lane_offsets) == []


# ---------------------------------------------------------------- a through road at a turn
# vct-0015 (a validation draw, control/traffic, t_junction right, 3 lanes): a bus in the kerb
# lane coming up from behind at 8.6 m/s went straight on while the ego turned right from the
# inner lane. Laid along the route's turn, the bus was read as turning with the ego, beside
# it, and the ego cut across its lane (impact at 8.9 m/s).

def test_an_actor_going_straight_on_is_not_laid_along_the_routes_junction_turn():
    from worlds.layouts import make_junction
    route = make_junction().routes["right"]                    # turns right at s = 60 m
    obs = _oncoming_observation(route, 20.0, 10.0, -3.5, -9.0)   # speed < 0: along the route
    tracks, straight = _straight_track(obs)
    assert straight
    assert tracks["l"][0, -1] > 5.0        # beyond the turn its straight line lies left of the turned route


T_JUNCTION_BUS_FROM_BEHIND = """\
name: t-junction-bus-from-behind
seed: 1300000
runs_per_scenario: 1
duration_s: 9
planner: {name: expert}
controller: {name: mpc}
scenarios:
  - id: vct-0015-control-traffic-t_junction-right
    type: control
    world: {layout: t_junction, direction: right, lanes: 3, lane_width_m: 3.5, junction_angle_deg: 61.0}
    ego: {speed_mps: 7.347, route: right}
    actors:
      - {kind: bus, waypoints: [[0.0, -27.504, -7.0], [32.0, 248.842, -7.0]]}
      - {kind: truck, waypoints: [[0.0, 246.615, 3.5], [32.0, 41.792, 3.5]]}
      - {kind: truck, waypoints: [[0.0, 225.516, 10.5], [24.119, -99.499, 10.5]]}
      - {kind: car, waypoints: [[0.0, 261.608, 10.5], [26.797, -99.499, 10.5]]}
"""


def test_closed_loop_the_ego_turning_right_lets_the_bus_going_straight_on_pass(tmp_path):
    row = _first_run(tmp_path, T_JUNCTION_BUS_FROM_BEHIND)
    assert not row["collided"] and not row["offroad"]


# ---------------------------------------------------------------- comfort and refuge
def test_a_sudden_option_costs_its_step_from_the_planned_acceleration():
    """A sudden braking option pays sudden_step_cost per m/s^2 its step exceeds
    sudden_free_step; the jerk-limited ones cost their deceleration alone."""
    expert = ExpertPlanner()
    c = expert.cfg
    dec, _, soft, cost = expert._options(10.0, a0=1.0)
    sudden = (~soft) & (dec > 0)
    step = 1.0 + dec[sudden]
    excess = np.maximum(0.0, step - c.sudden_free_step)
    expected = dec[sudden] + c.sudden_brake_cost + c.sudden_step_cost * excess
    assert cost[sudden] == pytest.approx(expected)
    first_soft_stop = 1 + len(c.decels) + len(c.hold_decels) * len(c.hold_speed_ratios)
    stop_soft = soft & (np.arange(len(dec)) >= first_soft_stop)
    assert cost[stop_soft] == pytest.approx(dec[stop_soft])
    # the gentlest jerk-limited stop is cheaper than the gentlest sudden one from cruise
    assert cost[stop_soft].min() < cost[sudden].min()


def test_a_standstill_in_the_path_of_an_oncoming_car_is_no_refuge():
    """An oncoming car in the ego's lane that would reach a stopped ego only after the
    horizon still rules the stop out: stopping options conflict at the horizon's end."""
    route = make_straight().routes["straight"]
    obs = _oncoming_observation(route, 0.0, 110.0, 0.0, 6.0, ego_speed=11.0)
    expert = ExpertPlanner()
    frame = RouteFrame(obs.route)
    tracks = expert._actor_tracks(obs, frame)
    s_prof = expert._profiles(11.0, 11.0)
    first, _ = expert._first_conflict(s_prof, lambda s: np.zeros_like(s), 0.0, tracks)
    v_end = np.diff(s_prof[:, -2:], axis=1)[:, 0] / expert.cfg.dt
    assert (first[v_end < 0.5] >= 0).all()
    # the same car in its own lane (l = +3.5) leaves the stops free
    obs = _oncoming_observation(route, 0.0, 110.0, 3.5, 6.0, ego_speed=11.0)
    tracks = expert._actor_tracks(obs, RouteFrame(obs.route))
    first, _ = expert._first_conflict(s_prof, lambda s: np.zeros_like(s), 0.0, tracks)
    assert (first[v_end < 0.5] < 0).all()


def test_the_time_beyond_the_centre_line_is_counted_between_plans():
    """The run's time with the car beyond the centre line (which the driving-direction
    compliance scores in steps) is integrated from the plans' lateral offsets, linear in
    between; an earlier plan time starts it afresh."""
    expert = ExpertPlanner()
    for t, l in [(0.0, 0.0), (0.5, 1.0), (1.0, 2.5), (1.5, 3.5), (2.0, 3.5), (2.5, 1.0)]:
        expert._count_oncoming(t, l, 1.75)
    # 1.0 -> 2.5 crosses at 1.75 (half way: 0.25 s), 1.5 s beyond, 3.5 -> 1.0 crosses at 0.35 s.
    assert expert._oncoming_s == pytest.approx(0.25 + 1.0 + 0.35)
    expert._count_oncoming(0.0, 3.0, 1.75)
    assert expert._oncoming_s == 0.0


def test_the_conflict_geometry_shared_by_a_plans_candidates_changes_no_answer():
    """A plan measures the path-independent part of its conflicts once (_conflict_geometry)
    and hands it to every candidate: each answer, tangent costs on a bend included, equals
    the one measured afresh, whatever candidates ran before on the same geometry."""
    route = make_curve().routes["straight"]     # the curve world's one route, a bend
    expert = ExpertPlanner()
    s_prof = expert._profiles(11.0, 11.0)
    costs = []
    for speed in (6.0, 0.0):                     # an oncoming car; a standing one (tangent costs)
        obs = _oncoming_observation(route, 0.0, 60.0, 0.0, speed, ego_speed=11.0)
        frame = RouteFrame(obs.route)
        tracks = expert._actor_tracks(obs, frame)
        curvature = _route_curvature(frame, signed=True)
        shared = expert._conflict_geometry(s_prof, 0.0, tracks)
        for lt in (0.0, 3.5, -2.0, 1.0):
            def lpath(s, lt=lt):
                return _quintic(s, 0.0, 0.0, 0.0, lt, 30.0)
            for margin in (None, expert.cfg.tight_lat_margin):
                fresh = expert._first_conflict(s_prof, lpath, 0.0, tracks, curvature, lat_margin=margin)
                reused = expert._first_conflict(s_prof, lpath, 0.0, tracks, curvature, lat_margin=margin,
                                                geometry=shared)
                assert all(np.array_equal(a, b) for a, b in zip(fresh, reused, strict=True))
                costs.append(fresh)
    # not vacuous: some paths meet the car, some are clear, some pay a tangent cost
    assert any((first >= 0).any() for first, _ in costs) and any((first < 0).any() for first, _ in costs)
    assert any((extra > 0).any() for _, extra in costs)


# ---------------------------------------------------------------- a vehicle pulling out
# val-0073: a car leaving a driveway 14 m right of the road sets off at 2.2 s (2.6 m/s^2) to
# cross at 8.6 m/s. Read as keeping its low speed (and at most 3 m/s faster), it seemed to
# block the ego's lane for seconds; the expert swerved into the oncoming lane, where the car
# was going, then braked hard (comfort 0 in both runs).

def _pulling_out_observation(t: float, kind: str = "car", t_start: float = 0.25,
                             accel: float = 2.5) -> Observation:
    """Straight world, the ego on the reference line at s = 0 at 12 m/s; an actor standing
    at (s, l) = (60, -14) facing across the road (+l) that sets off at t_start at accel."""
    route = make_straight().routes["straight"]
    e2w = ego_on_route(route, 0.0)
    ego_xy, rot = e2w[:2, 3], e2w[:2, :2]
    yaw = route.heading_at(60.0) + np.pi / 2
    heading = np.array([np.cos(yaw), np.sin(yaw)])
    dt = max(t - t_start, 0.0)
    xy = np.asarray(route.position(60.0, -14.0)) + 0.5 * accel * dt**2 * heading
    vel = accel * dt * heading
    steps = PLAN_DT * np.arange(1, T_MOT + 1)
    pred = ((xy[None] + vel[None] * steps[:, None]) - ego_xy) @ rot
    centre = (xy - ego_xy) @ rot
    size = (4.5, 1.9, 1.5) if kind == "car" else (0.6, 0.6, 1.75)
    box = [centre[0], centre[1], size[2] / 2, *size, np.pi / 2]
    gt = GroundTruth(boxes=np.array([box]), classes=[kind], velocities=(vel @ rot)[None],
                     ids=np.array([5]), is_target=np.array([True]), predicted_xy=pred[None])
    ego = EgoState(speed=12.0, velocity=np.array([12.0, 0.0]), acceleration=np.zeros(2),
                   yaw_rate=0.0, canbus=np.zeros(16))
    return Observation(timestamp=t, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                       route=route_ahead(route, 0.0), command=Command.STRAIGHT, ground_truth=gt)


def _tracks_at_first_moving_sample(kind: str) -> dict:
    expert = ExpertPlanner()
    expert._remember(_pulling_out_observation(0.0, kind))                 # at rest
    obs = _pulling_out_observation(0.5, kind)                             # 0.6 m/s, set off at 0.25 s
    expert._remember(obs)
    return expert._actor_tracks(obs, RouteFrame(obs.route))


def test_a_vehicle_pulling_out_is_predicted_to_go_on_speeding_up():
    """At its first moving sample a vehicle that set off from rest likely goes on speeding up
    (up to pull_out_speed) and across the ego's lane; keeping its walking pace is the less
    likely track."""
    tracks = _tracks_at_first_moving_sample("car")
    # Its velocity kept; speeding up at the rate its speed shows; at half that rate.
    assert list(tracks["actor"]) == [0, 0, 0] and list(tracks["likely"]) == [False, True, True]
    straight, speeding, slower = tracks["l"]
    assert straight[-1] < -10.0                         # at 0.6 m/s it would not reach the road
    assert speeding.max() > 2.0                         # across the ego's lane within the horizon
    assert straight[-1] < slower[-1] < speeding[-1]
    speed = np.hypot(*np.diff(np.stack([tracks["s"][1], speeding]), axis=1)) / PLAN_DT
    assert speed.max() <= ExpertConfig().pull_out_speed + 1e-6


def test_a_pedestrian_setting_off_is_no_vehicle_pulling_out():
    """A pedestrian that starts walking keeps its likely straight line; its speeding up is
    capped at max_speed_gain, not at a vehicle's road speed."""
    tracks = _tracks_at_first_moving_sample("pedestrian")
    assert list(tracks["likely"]) == [True, True]
    speed = np.hypot(*np.diff(np.stack([tracks["s"][1], tracks["l"][1]]), axis=1)) / PLAN_DT
    assert speed.max() <= 0.625 + ExpertConfig().max_speed_gain + 1e-6


PULLING_OUT = """\
name: pulling-out
seed: 0
runs_per_scenario: 2
duration_s: 9
planner: {name: expert}
controller: {name: mpc}
scenarios:
  - id: pulling-out
    type: side
    world: {layout: straight, lanes: 2, lane_width_m: 3.6, length_m: 300.0}
    ego: {speed_mps: 15.1}
    actors:   # val-0073's target: standing 14 m right of the road until 2.2 s, then across
      - kind: car
        target: true
        waypoints: [[0.0, 92.018, -14.378], [2.166, 92.018, -14.378], [2.416, 92.003, -14.301],
                    [2.666, 91.958, -14.071], [2.916, 91.882, -13.686], [3.166, 91.775, -13.148],
                    [3.416, 91.639, -12.456], [3.666, 91.471, -11.61], [3.916, 91.274, -10.61],
                    [4.166, 91.046, -9.456], [4.416, 90.788, -8.149], [4.666, 90.499, -6.688],
                    [4.916, 90.18, -5.073], [5.166, 89.83, -3.304], [5.416, 89.451, -1.381],
                    [5.584, 89.178, 0.0], [11.706, 79.003, 51.499]]
        jitter: {s_m: 1.0, time_s: 0.25}
"""


@pytest.mark.parametrize("run_index", [0, 1])
def test_closed_loop_a_car_pulling_out_is_let_across_in_lane(tmp_path, run_index):
    """Seen speeding up from its first moving sample, the car is let across in lane: no
    collision, no swerve over the centre line towards where it is going (what the expert
    did when the first moving sample's speed-up was read without the road-speed cap and
    the half-rate track). How hard it brakes: docs/experiments.md (val-0073)."""
    row = _first_run(tmp_path, PULLING_OUT, run_index)
    assert not row["collided"] and row["oncoming_time_s"] == 0.0, row


# ---------------------------------------------------------------- speed along the path
# val-0098 / -0018: the ego turning left at a T-junction moved to the outer lane of the arm
# (l = -3.3) to let an oncoming car pass. The speed profile was laid along the route's
# stations, and 3.3 m outside a 13 m turn a station is 1.25 m of path: the car drove a
# quarter faster than planned, through the turn at 6-8 m/s^2 lateral (comfort 0).

def test_the_planned_speed_is_the_speed_along_the_path_off_the_route_in_a_turn():
    from worlds.layouts import make_junction
    route = make_junction().routes["left"]
    mid, kappa = _route_curvature(RouteFrame(route_ahead(route, 0.0)), signed=True)
    s_turn = float(mid[np.argmax(kappa)]) - 6.0                # just into the left turn
    l_ego = -3.5                                               # its outside
    e2w = ego_on_route(route, s_turn)
    e2w[:2, 3] = np.asarray(route.position(s_turn, l_ego))
    gt = GroundTruth(boxes=np.zeros((0, 7)), classes=[], velocities=np.zeros((0, 2)),
                     ids=np.zeros(0, dtype=int), is_target=np.zeros(0, dtype=bool))
    ego = EgoState(speed=5.0, velocity=np.array([5.0, 0.0]), acceleration=np.zeros(2),
                   yaw_rate=0.0, canbus=np.zeros(16))
    obs = Observation(timestamp=0.0, images={}, calibration={}, ego2world=e2w, ego_state=ego,
                      route=route_ahead(route, s_turn), command=Command.LEFT, ground_truth=gt)
    expert = ExpertPlanner(ExpertConfig(lane_offsets=(l_ego,)))
    expert._target_l = l_ego
    traj = expert.plan(obs).trajectory                          # (T_PLAN, 2) ego frame
    speed = np.linalg.norm(np.diff(np.vstack([np.zeros(2), traj]), axis=0), axis=1) / PLAN_DT
    assert speed[:4] == pytest.approx(5.0, rel=0.02), speed    # 6.3 m/s along the stations


# ---------------------------------------------------------------- a later pass
# val-0016 run 1: a motorcycle oncoming on a one-lane road drifts into the ego's lane. The
# pass over the centre line began at once, 3 s before the meeting, and kept the car beyond
# the line for 2.55 s: driving-direction compliance 0 (more than 2 s). Keeping the lane
# 10-20 m longer crosses the line later.

ONE_LANE_DRIFT_IN = """\
name: generated-val
seed: 1000000
runs_per_scenario: 2
duration_s: 9
planner: {name: expert}
controller: {name: mpc}
scenarios:
  - id: val-0016-frontal-drift_in-junction
    type: frontal
    world: {layout: junction, lanes: 1, lane_width_m: 3.5, junction_angle_deg: 61.0, length_m: 300.0}
    ego: {speed_mps: 10.514}
    actors:
      - kind: motorcycle
        target: true
        waypoints: [[0.0, 69.63, 3.5], [0.378, 67.734, 3.5], [2.495, 57.877, -0.466], [32.0, -90.177, -0.466]]
        jitter: {s_m: 5.0, l_m: 0.3}
"""


@pytest.mark.parametrize("run_index", [0, 1])
def test_closed_loop_a_pass_over_the_centre_line_begins_late_enough(tmp_path, run_index):
    """No collision, and at most 2 s beyond the centre line (1.9 s in both runs; 1.9 and
    2.55 s when every pass began at once)."""
    row = _first_run(tmp_path, ONE_LANE_DRIFT_IN, run_index)
    assert not row["collided"] and row["oncoming_time_s"] <= 2.0, row["oncoming_time_s"]
