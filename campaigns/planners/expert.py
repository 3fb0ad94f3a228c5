"""The privileged expert: a careful driver that stays in lane, follows the route's command,
cruises at the run's initial speed, and brakes or swerves around threats.

Inputs are Observation.route, ego2world, ego speed and GroundTruth (boxes, velocities,
predicted_xy: each actor's motion as a careful driver would estimate it, filled by the
runner). Each call:
1. expresses ego and actors in route coordinates (s, l); an actor on the road heading along
   it follows the road: its predicted displacement, split into the road's tangent and
   normal where it is, is laid along the road's bends (a constant-velocity track is a
   straight line in the world, which on a bend crosses the lanes); an actor seen turning
   while slowing over its last 1.5 s (yaw rate read against the road's heading, so that a
   bend is no turn) is expected to go on turning (until across the road), at its speed or
   still slowing, and its straight line becomes a less likely track; an oncoming actor
   turning toward the ego's side faster than a lane change does (over its last 0.5 s), or
   as fast as a turn begins where a road opens off the ego's right near it, may go on
   turning at its speed (and, at its onset, tighter), beside its straight line; an actor heading along
   the road while moving across it at lane_change_lat_speed or more is changing lanes: it
   likely ends at the centre of the lane it moves into, less likely goes on across (where
   the route turns off at a junction ahead, an oncoming actor on the road that goes straight
   on there is read on that road's lanes);
2. builds candidate lateral paths: stay on the current lane target, or move to a
   neighbouring lane (a lane width either side), or just far enough beside a standing
   actor, with a quintic lateral profile l(s) (from the previous plan's offset, slope and
   curvature) over a comfortable or an evasive length; paths that leave the road (road boundaries of the
   ground-truth map) are dropped; a path beyond the centre line also comes with ways back
   to the own lane (after holding the oncoming lane 0-20 m), where it is the best so far
   or nothing is clear;
3. for each path, picks the gentlest longitudinal profile (track the cruise speed, else
   constant decelerations up to the braking limit, or slowing at a limited jerk to a lower
   speed that it then keeps, to let a road user cross) whose footprint keeps clear of every
   actor's predicted footprint over the horizon (an s-t occupancy check), the likely tracks
   a must, the less likely ones at a cost; where none keeps the lateral margin, one that
   keeps a tight margin beside actors that show no manoeuvre, at a high cost;
4. chooses the cheapest path (braking hard, stopping, speed given up, leaving the own
   lane, time beyond the centre line and the run's steps of driving-direction compliance it
   crosses, evasive length and switching target cost), with
   hysteresis so that it commits to a manoeuvre;
5. samples the chosen (s(t), l(s)) at t + 0.5 ... 3.0 s and returns it in the ego frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bridgead.interface import PLAN_DT, T_MOT, Observation, Plan, RoadLanes
from campaigns.metrics import ONCOMING_TOLERANCE_S, ONCOMING_VIOLATION_S
from campaigns.planners.common import PLAN_TIMES, ego_pose, ego_to_world, world_to_ego
from campaigns.planners.lanes import lane_targets, road_follow_reach, road_lanes
from campaigns.planners.numeric import clip
from campaigns.planners.route_frame import RouteFrame
from controllers.interface import wrap_angle

VEHICLE_CLASSES = ("car", "truck", "bus", "motorcycle")   # of bridgead.interface.ACTOR_CLASSES


@dataclass(frozen=True)
class ExpertConfig:
    # m, lateral targets (None: from the road's lanes, campaigns/planners/lanes.py): the
    # reference lane, its neighbours, and the outer lane's kerb side (kerb_side_offset left
    # of the right kerb; -4.1 on the presets, 0.2 m from the kerb at -5.25): a stopped car
    # poking 0.4 m into the outer lane leaves less than lat_margin beside the outer lane's
    # centre, but room on its kerb side, which a careful driver takes before the oncoming lane.
    lane_offsets: tuple[float, ...] | None = None
    kerb_side_offset: float = 1.15   # m
    ego_length: float = 4.5          # m (worlds.vehicle.VehicleParams)
    ego_width: float = 1.85          # m
    rear_overhang: float = 0.85      # m, rear axle to rear bumper
    lat_margin: float = 0.5          # m, kept beside actors
    # Where no path keeps lat_margin, one that keeps this much beside actors that show no
    # manoeuvre is no collision: passing a truck 0.3 m closer than planned beats braking
    # into it (a fallback that read a margin short by 2 cm as a crash steered the ego back
    # across the truck's path).
    tight_lat_margin: float = 0.15   # m
    tight_cost: float = 20.0         # m/s^2 of braking, for a pass that keeps only that
    # m, how far a pass beyond the centre line holds its lane before the way back begins
    # (after reaching it; the way back over a comfortable or an evasive length)
    return_holds_m: tuple[float, ...] = (0.0, 10.0, 20.0)
    # m: a pass beyond the centre line may also begin this far ahead, the car keeping its
    # lane until then: crossing the line later (and so spending less time beyond it, what
    # the driving-direction compliance counts) where the way is clear until then.
    pass_delays_m: tuple[float, ...] = (10.0, 20.0)
    # A standing actor ahead within ttc_horizon_s is passed with tangent_margin beside the
    # car's straight tangent (see _tangent_conflict; nuPlan's time-to-collision horizon, as
    # campaigns.metrics.TTC_THRESHOLD_S).
    ttc_horizon_s: float = 0.95      # s
    tangent_margin: float = 0.2      # m
    tangent_cost: float = 1.5        # m/s^2 of braking, for an option whose tangent meets one
    lon_margin: float = 1.0          # m, kept before/after actors when passing them
    follow_margin: float = 2.0       # m, kept behind an actor in the ego's path
    headway_s: float = 0.6           # s, extra following margin per m/s of closing speed
    max_lat_accel: float = 3.0       # m/s^2, sets the speed through bends and turns
    curve_decel: float = 1.5         # m/s^2, slowing down ahead of a bend
    steer_brake_decel: float = 5.0   # m/s^2, hardest braking while changing lane (one of decels)
    horizon_s: float = 6.0           # s, the predicted motion's length (T_MOT * 0.5)
    dt: float = 0.1                  # s, profile integration step
    max_accel: float = 1.5           # m/s^2, back to cruise
    cruise_gain: float = 0.6         # 1/s, speed tracking
    cruise_jerk: float = 2.0         # m/s^3, speed tracking acceleration change (nuPlan comfort: 4.13)
    decels: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)  # m/s^2
    # Slowing down and holding a lower speed (a fraction of the present one), to let a road
    # user cross the lane ahead without stopping; costs its deceleration plus the speed lost.
    hold_decels: tuple[float, ...] = (1.0, 2.0, 3.0)    # m/s^2
    hold_speed_ratios: tuple[float, ...] = (0.3, 0.6)
    speed_loss_cost: float = 2.0     # per fraction of the present speed given up
    brake_jerk: float = 3.0          # m/s^3, how fast a jerk-limited option's braking sets in and eases off
    # m/s^2, jerk-limited braking to a standstill
    soft_decels: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0)
    sudden_brake_cost: float = 0.3   # braking at once, for the jerk it costs the passengers ...
    # ... and per m/s^2 of its step from the planned acceleration beyond sudden_free_step: a
    # step of 2 m/s^2 reads as ~5 m/s^3 of jerk on nuPlan's filtered 10 Hz signal (bound 4.13),
    # so a sudden option is taken only where no jerk-limited one is clear.
    sudden_step_cost: float = 0.5
    sudden_free_step: float = 1.0    # m/s^2
    comfort_change_s: float = 3.2    # s, a lane change at cruise
    evasive_change_s: float = 2.1    # s, an evasive swerve (about 5 m/s^2 peak lateral at 3.5 m)
    min_change_m: float = 14.0       # m, shortest lateral manoeuvre
    boundary_clearance: float = 0.15  # m, between ego side and a road boundary
    road_follow_max_angle_deg: float = 30.0   # an actor heading this close to the road's axis ...
    road_follow_max_offset: float = 10.0      # m, ... this near the reference line follows the road
    # ... unless the route turns off within its reach: route bends sharper than this are
    # junction turns (12-15 m, worlds/layouts/crossings.py), the road's bends are 40 m or wider.
    junction_turn_radius: float = 30.0        # m
    # Manoeuvres read from the actors' recent motion (see _manoeuvres).
    manoeuvre_window_s: float = 1.5   # s, the past the yaw rate and acceleration are fitted over
    manoeuvre_min_speed: float = 1.0  # m/s, slower samples have no reliable heading
    min_yaw_rate: float = 0.05        # rad/s, a turn below this is noise (a straight line)
    # rad/s: an actor in an oncoming lane turning this fast toward the ego's side (over its
    # last two samples; most lane changes turn slower) may be turning across the
    # ego's path without slowing first: it may go on turning, beside keeping its heading
    # (read as keeping it, the expert swerved into where the car was going; val-0099).
    turn_yaw_rate: float = 0.45
    # ... or this fast where a road opens off the ego's right side near it (no kerb between
    # the ego's lane and beyond its right kerb within turn_opening_reach_m of the actor's
    # station): the first half second of a left turn across (vsd-0000, a validation draw:
    # 0.29 rad/s, read as a drift into the ego's lane, the expert moved to the outer lane
    # the car was turning into). Where no road opens, such a turn would leave the road.
    turn_onset_yaw_rate: float = 0.25
    turn_opening_reach_m: tuple[float, float] = (-15.0, 5.0)   # m, stations about the actor's
    # A turn across read at its onset understates how tight it gets: the car may also turn
    # at its speed on this radius (m; a left turn into a junction's arm), a second likely
    # track (vsd-0000: read at 0.29 rad/s, the turn seemed to cross the outer lane behind
    # the ego, which went on at its speed; the car turned at 0.7 rad/s).
    across_turn_radius: float = 8.0
    across_turn_lat_accel: float = 4.0   # m/s^2, ... at no more than this lateral acceleration
    max_yaw_rate: float = 1.0         # rad/s (a car at 5 m/s on a 5 m radius)
    min_accel: float = 0.3            # m/s^2, a speed change below this is noise
    accel_range: tuple[float, float] = (-6.0, 2.0)   # m/s^2, what an estimate is clipped to
    max_turn_to_road: float = float(np.pi / 2)   # rad, a turn ends across the road (into a crossing arm)
    max_speed_gain: float = 3.0       # m/s, an accelerating actor is extrapolated at most this much faster
    # A vehicle that set off from rest within pull_out_window_s (seen slower than
    # rest_speed, now moving) is pulling out, into the road: it likely goes on
    # speeding up to a road speed, up to pull_out_speed (m/s), and keeping its present low
    # speed is the less likely track (val-0073: a car leaving a driveway at 2.2 m/s, read as
    # keeping that speed and at most 3 m/s faster, seemed to block the lane for seconds; the
    # expert swerved into the oncoming lane, where the car went, then braked hard).
    # It speeds up at what its speed shows, up to pull_out_accel (m/s^2; a firm pull-out,
    # above accel_range's bound for traffic: read at 2.0, a car speeding up at 2.6 m/s^2
    # seemed to arrive late enough to be passed in front, vsd-0023).
    rest_speed: float = 0.1           # m/s
    pull_out_window_s: float = 4.0    # s
    pull_out_speed: float = 10.0      # m/s
    pull_out_accel: float = 3.0       # m/s^2
    lane_change_lat_speed: float = 0.25   # m/s across the road: an actor heading along it changes lanes
    # A lane-changing actor that crossed a lane's centre within manoeuvre_window_s and is
    # still within this fraction of a lane width past it is settling into that lane.
    lane_settle_fraction: float = 0.15
    # A manoeuvring actor's straight line (its velocity kept) is the less likely way it goes
    # on: an option that crosses only that is taken when clear of the likely ones, at this
    # extra cost (m/s^2 of braking; a stop costs stop_cost + the deceleration).
    unlikely_conflict_cost: float = 4.0
    # A lane-changing actor going on across the lane it entered (its straight line) is less
    # likely still: it would drive off the far side of the road.
    drift_on_cost: float = 1.0
    # Costs (units: m/s^2 of braking).
    stop_cost: float = 3.0           # coming to a standstill behind something
    off_lane_cost: float = 0.6       # per lane width away from the reference lane, per plan
    oncoming_lane_cost: float = 0.8  # extra for a lane beyond the centre line (l > 1.75 on the presets)
    oncoming_time_cost: float = 1.0  # per s the plan keeps the car's centre beyond the centre line
    # ... and per threshold of the driving-direction compliance (campaigns.metrics) that the
    # run's time beyond it so far plus the plan's passes: a pass that needs a little more
    # than 2 s there scores as badly as one that takes the rest of the run.
    oncoming_levels_s: tuple[float, ...] = (ONCOMING_TOLERANCE_S, ONCOMING_VIOLATION_S)
    oncoming_level_cost: float = 1.0
    evasive_cost: float = 1.0
    switch_cost: float = 0.4         # changing the committed target
    reversal_cost: float = 3.0       # ... to one on the other side of the car, mid-manoeuvre
    collision_cost: float = 100.0


def _quintic(s: np.ndarray, s0: float, l0: float, dl0: float, lt: float, length: float,
             ddl0: float = 0.0) -> np.ndarray:
    """Lateral offset l(s): from (l0, slope dl0, curvature ddl0) at s0 to (lt, 0, 0) at
    s0 + length. Starting from the previous plan's curvature keeps the lateral acceleration
    continuous from one plan to the next (a profile restarted with none makes a step in the
    steering every plan, which the passengers feel as lateral jerk)."""
    s = np.asarray(s, dtype=float)
    u = clip((s - s0) / length, 0.0, 1.0)
    # Quintic Hermite basis in u with derivatives scaled by length, in Horner form (the
    # planner evaluates it on every option's footprint: tens of thousands of points a plan):
    # h5 = 10u^3 - 15u^4 + 6u^5 (h0 = 1 - h5), h1 = u - 6u^3 + 8u^4 - 3u^5,
    # h2 = u^2/2 - 3u^3/2 + 3u^4/2 - u^5/2.
    u2 = u * u
    u3 = u2 * u
    out = l0 + (lt - l0) * (u3 * (10.0 + u * (-15.0 + 6.0 * u)))
    if dl0 != 0.0:
        out += dl0 * length * (u - u3 * (6.0 + u * (-8.0 + 3.0 * u)))
        out = np.where(s < s0, l0 + dl0 * (s - s0), out)
    if ddl0 != 0.0:
        out += ddl0 * length**2 * (0.5 * u2 - u3 * (1.5 + u * (-1.5 + 0.5 * u)))
    return out


def _lateral_path(s: np.ndarray, s0: float, l0: float, dl0: float, lt: float, length: float,
                  ddl0: float = 0.0, back: tuple[float, float, float] | None = None) -> np.ndarray:
    """Lateral offset l(s) (m) of a path to lt (_quintic) and, given back = (station s_b,
    l_b, length L_b) with s_b at or beyond s0 + length, back to l_b over L_b from s_b: a
    pass through the oncoming lane that returns to the own lane once past."""
    out = _quintic(s, s0, l0, dl0, lt, length, ddl0)
    if back is None:
        return out
    s_b, l_b, length_b = back
    return np.where(np.asarray(s) >= s_b, _quintic(s, s_b, lt, 0.0, l_b, length_b), out)


def _route_curvature(frame: RouteFrame, signed: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
    """|Curvature| (1/m; signed: left positive) of the route at its segment midpoints
    (stations, m), smoothed over three segments; None for a route of fewer than three segments."""
    heading = np.unwrap(frame.heading(frame.s[:-1] + 1e-6))                # per segment
    mid = 0.5 * (frame.s[:-1] + frame.s[1:])
    if len(mid) < 3:
        return None
    kappa = np.gradient(heading, mid)
    kappa = kappa if signed else np.abs(kappa)
    return mid, np.convolve(kappa, np.ones(3) / 3, mode="same")


class ExpertPlanner:
    name = "expert"
    privileged = True
    needs_images = False

    def __init__(self, config: ExpertConfig | None = None):
        self.cfg = config or ExpertConfig()
        self.reset()

    def reset(self) -> None:
        self._cruise: float | None = None
        self._target_l = 0.0
        # The last plan's lateral profile: (anchor world xy (2,), l0, dl0, target l, length, ddl0,
        # way back (station past the anchor, l, length) or None); see _lateral_path.
        self._prev_lateral: tuple | None = None
        # The run's time so far with the car beyond the centre line (s), and the last plan's
        # (time, l) it is integrated from.
        self._oncoming_s = 0.0
        self._last_l: tuple[float, float] | None = None
        # Where the chosen way back to the own lane starts: (world xy (2,), its target l).
        self._return_start: tuple[np.ndarray, float] | None = None
        self.last_choice: dict | None = None   # for logging and tests
        # The last plan's time and its acceleration profile (on the cfg.dt grid): where a
        # new plan's speed tracking starts from.
        self._prev_accel: tuple[float, np.ndarray] | None = None
        # Each actor's recent world states (t, x, y, yaw, speed), oldest first: the past its
        # manoeuvre is read from (privileged like its box: what it did so far, no script).
        self._history: dict[int, list[tuple[float, float, float, float, float]]] = {}
        # The last time (s) each actor was seen at rest (slower than rest_speed).
        self._at_rest: dict[int, float] = {}

    # ------------------------------------------------------------------ scene
    def _remember(self, obs: Observation) -> None:
        """Adds the actors' world states now to their histories, keeping the last
        manoeuvre_window_s (a second observation at the same time replaces the first; one
        from an earlier time starts every history afresh), and when each was last at rest."""
        gt = obs.ground_truth
        t = float(obs.timestamp)
        if any(h[-1][0] > t + 1e-9 for h in self._history.values() if h):
            self._history, self._at_rest = {}, {}
        if gt is None or len(gt.ids) == 0:
            self._history, self._at_rest = {}, {}
            return
        boxes = np.asarray(gt.boxes, dtype=float)
        xy = ego_to_world(obs.ego2world, boxes[:, :2])
        _, ego_yaw = ego_pose(obs)
        speed = np.hypot(*np.asarray(gt.velocities, dtype=float).T)
        history = {}
        for n, actor_id in enumerate(np.asarray(gt.ids).tolist()):
            h = [x for x in self._history.get(int(actor_id), [])
                 if t - self.cfg.manoeuvre_window_s - 1e-6 <= x[0] < t - 1e-9]
            h.append((t, float(xy[n, 0]), float(xy[n, 1]), float(boxes[n, 6] + ego_yaw), float(speed[n])))
            history[int(actor_id)] = h
            if speed[n] < self.cfg.rest_speed:
                self._at_rest[int(actor_id)] = t
        self._history = history
        self._at_rest = {a: t_rest for a, t_rest in self._at_rest.items() if a in history}

    def _pulling_out(self, actor_id: int) -> bool:
        """Whether an actor is moving, having been at rest within pull_out_window_s."""
        h = self._history.get(int(actor_id), [])
        t_rest = self._at_rest.get(int(actor_id))
        return bool(h) and t_rest is not None and h[-1][4] >= self.cfg.rest_speed \
            and h[-1][0] - t_rest <= self.cfg.pull_out_window_s + 1e-9

    def _moving_samples(self, actor_id: int) -> np.ndarray | None:
        """(M, 5) the actor's latest samples (t, x, y, yaw, speed) in a row at
        manoeuvre_min_speed or faster, oldest first; None with fewer than two."""
        moving = []
        for sample in reversed(self._history.get(int(actor_id), [])):
            if sample[4] < self.cfg.manoeuvre_min_speed:
                break
            moving.append(sample)
        return np.array(moving[::-1]) if len(moving) >= 2 else None

    def _manoeuvre(self, actor_id: int, frame: RouteFrame,
                   max_accel: float | None = None) -> tuple[float, float] | None:
        """(yaw rate relative to the road, rad/s; acceleration, m/s^2, at most max_accel,
        by default accel_range's) of an actor, fitted (least squares) over its recent
        samples, or None with fewer than two moving samples in a row (one after rest:
        _pull_out_accel): a standing actor's heading says nothing (an actor starting off
        reports a heading flipped by pi). The heading is read against the road's at the
        actor's station, so that following a bend is no turn (the road-following reads that)."""
        c = self.cfg
        lo, hi = c.accel_range[0], c.accel_range[1] if max_accel is None else max_accel
        arr = self._moving_samples(actor_id)                               # (M, 5)
        if arr is None:
            return self._pull_out_accel(actor_id, hi)
        s, _ = frame.project(arr[:, 1:3])
        relative = np.unwrap(arr[:, 3] - frame.smooth_heading(s))
        yaw_rate = float(np.polyfit(arr[:, 0], relative, 1)[0])
        accel = float(np.polyfit(arr[:, 0], arr[:, 4], 1)[0])
        return (float(clip(yaw_rate, -c.max_yaw_rate, c.max_yaw_rate)), float(clip(accel, lo, hi)))

    def _since_rest(self, actor_id: int) -> np.ndarray | None:
        """(M, 5) an actor's samples from the last one at rest (slower than rest_speed) on,
        where the latest is not: it set off within manoeuvre_window_s. None otherwise."""
        c = self.cfg
        h = self._history.get(int(actor_id), [])
        if len(h) < 2 or h[-1][4] < c.rest_speed:
            return None
        arr = np.array(h)
        rest = np.flatnonzero(arr[:, 4] < c.rest_speed)
        return arr[rest[-1]:] if rest.size else None

    def _pull_out_accel(self, actor_id: int, max_accel: float) -> tuple[float, float] | None:
        """(0, acceleration m/s^2, at most max_accel) of an actor that set off from rest and
        shows one moving sample so far: its speed, reliable where its heading is not yet,
        fitted over the samples since rest (a car pulling out is seen speeding up half a
        second before two moving samples would show it). None otherwise."""
        c = self.cfg
        arr = self._since_rest(actor_id)
        if arr is None:
            return None
        accel = float(np.polyfit(arr[:, 0], arr[:, 4], 1)[0])
        return (0.0, float(clip(accel, c.accel_range[0], max_accel))) if accel >= c.min_accel else None

    def _recent_turn(self, actor_id: int, frame: RouteFrame, lanes: RoadLanes,
                     bounds: np.ndarray | None = None, ego2world: np.ndarray | None = None) -> float | None:
        """The yaw rate (rad/s, relative to the road) over an actor's last two samples, where
        it is in an oncoming lane, heading against the route and turning toward the ego's
        side at turn_yaw_rate or more, or at turn_onset_yaw_rate or more where a road opens
        off the ego's right near its station (_road_opens_right, from the road boundaries
        bounds (M, 2, 2) world and the ego's pose ego2world); else None."""
        moving = self._moving_samples(actor_id)
        if moving is None:
            return None
        arr = moving[-2:]
        s, l = frame.project(arr[:, 1:3])
        rel = np.unwrap(arr[:, 3] - frame.smooth_heading(s))
        if not l[-1] > lanes.centre_line_l or np.cos(rel[-1]) > -0.5:   # not oncoming
            return None
        rate = float((rel[-1] - rel[-2]) / (arr[-1, 0] - arr[-2, 0]))
        # Heading -x along the road, a turn toward the ego's side (decreasing l) is a left turn.
        if rate >= self.cfg.turn_yaw_rate:
            return rate
        if rate >= self.cfg.turn_onset_yaw_rate and ego2world is not None and \
                self._road_opens_right(frame, float(s[-1]), lanes, bounds, ego2world):
            return rate
        return None

    def _road_opens_right(self, frame: RouteFrame, s_actor: float, lanes: RoadLanes,
                          bounds: np.ndarray | None, ego2world: np.ndarray) -> bool:
        """Whether, at some station within turn_opening_reach_m of s_actor (every 2.5 m), a
        line across the road from the ego's lane to 4 m beyond its right kerb touches no
        road boundary: a road (a junction's arm) opens off the ego's right there. Only where
        the map reaches (5 m inside the extent of its boundaries in the ego frame: the
        ground-truth map is cropped, and beyond the crop every line touches nothing)."""
        if bounds is None:
            return False
        extent = np.abs(world_to_ego(ego2world, bounds.reshape(-1, 2))).max(axis=0) - 5.0   # (2,)
        lo, hi = self.cfg.turn_opening_reach_m
        stations = s_actor + np.arange(lo, hi + 1e-9, 2.5)                  # (S,)
        across = np.arange(0.0, lanes.kerb_l[0] - 4.0, -0.25)               # (A,) l, m, 0.25 apart
        for st in stations:
            pts = frame.position(np.full(len(across), st), across)          # (A, 2) world
            if np.any(np.abs(world_to_ego(ego2world, pts)) > extent):
                continue
            if not self._too_close(pts, bounds, 0.2):
                return True
        return False

    def _hypotheses(self, manoeuvre: tuple[float, float] | None) -> tuple[list[tuple[float, float]], bool]:
        """(yaw rate, acceleration) pairs an actor may go on with besides keeping its
        velocity, and whether keeping its velocity stays a likely track. Turning while
        slowing is a turn (across the road at a junction, which takes a low speed): it
        goes on turning, at its speed or still slowing, and a straight line at its speed
        becomes the less likely track. Turning at a kept speed is a lane change or a
        drift, which ends in a lane: its velocity kept stays the track (no rows). Changing
        speed without turning: also at that acceleration."""
        if manoeuvre is None:
            return [], True
        c = self.cfg
        w, a = manoeuvre
        turning, slowing = abs(w) >= c.min_yaw_rate, a <= -c.min_accel
        if turning and slowing:
            return [(w, 0.0), (w, a)], False
        if abs(a) >= c.min_accel:
            return [(0.0, a)], True
        return [], True

    def _manoeuvre_track(self, xy0: np.ndarray, yaw0: float, v0: float, yaw_rate: float, accel: float,
                         off_road_axis: float = 0.0, max_speed: float | None = None
                         ) -> tuple[np.ndarray, np.ndarray]:
        """World xy (K, 2) and heading (K,) at 0, PLAN_DT, ... T_MOT * PLAN_DT s of an actor
        heading off_road_axis (rad) off the road's axis, turning at yaw_rate until it is
        max_turn_to_road off it (a turn ends across the road, into a crossing arm, not in a
        U-turn) and changing speed at accel (down to a standstill, up to max_speed, by
        default max_speed_gain faster)."""
        c = self.cfg
        sub = 5                                                            # integration steps per PLAN_DT
        dt = PLAN_DT / sub
        t = np.arange(T_MOT * sub + 1) * dt
        psi = yaw0 + clip(yaw_rate * t, min(0.0, -c.max_turn_to_road - off_road_axis),
                             max(0.0, c.max_turn_to_road - off_road_axis))
        v = clip(v0 + accel * t, 0.0, v0 + c.max_speed_gain if max_speed is None else max_speed)
        vel = v[:, None] * np.stack([np.cos(psi), np.sin(psi)], axis=1)
        xy = xy0 + np.concatenate([np.zeros((1, 2)), np.cumsum(0.5 * (vel[1:] + vel[:-1]) * dt, axis=0)])
        return xy[::sub], psi[::sub]

    def _actor_tracks(self, obs: Observation, frame: RouteFrame,
                      bounds: np.ndarray | None = None) -> dict[str, np.ndarray] | None:
        """Route-frame tracks over the horizon: s, l (R, K), half extents along/across the
        route (R, K), speed along the route (R, K), the actor each row is (R,), whether it
        is a likely track (R,) and what overlapping it costs if not (R,, m/s^2 of braking);
        K = T_MOT + 1 times. Rows 0..N-1 are the actors' predicted_xy (their velocity kept);
        the rows after them are the manoeuvres their recent motion shows (_hypotheses), then
        the lane changes (_lane_changes). A careful driver keeps clear of the likely tracks,
        and of the unlikely ones where that costs little: an actor seen turning or slowing
        likely goes on doing so, less likely on a straight line at its speed; a car moving
        across the lanes likely ends in the lane it enters. bounds: the road boundaries
        (_boundaries; read from obs if not given), where a road opens off the ego's right."""
        c = self.cfg
        gt = obs.ground_truth
        if gt is None or len(gt.ids) == 0:
            return None
        boxes = np.asarray(gt.boxes, dtype=float)                         # (N, 7)
        now = boxes[:, None, :2]                                           # (N, 1, 2) ego frame
        if gt.predicted_xy is not None:
            fut = np.asarray(gt.predicted_xy, dtype=float)                 # (N, T_MOT, 2)
        else:  # constant velocity from the ground-truth velocities
            steps = PLAN_DT * np.arange(1, T_MOT + 1)
            fut = now + np.asarray(gt.velocities, dtype=float)[:, None, :] * steps[None, :, None]
        xy = ego_to_world(obs.ego2world, np.concatenate([now, fut], axis=1))   # (N, K, 2) world
        _, ego_yaw = ego_pose(obs)
        yaw_w = boxes[:, 6] + ego_yaw                                      # (N,)
        psi = np.repeat(yaw_w[:, None], xy.shape[1], axis=1)               # (N, K) world heading
        actor = list(range(len(boxes)))
        unlikely: list[int] = []
        rows_xy, rows_psi = list(xy), list(psi)
        speed = np.hypot(*np.asarray(gt.velocities, dtype=float).T)
        lanes = road_lanes(obs)
        if bounds is None:
            bounds = self._boundaries(obs)
        for n, actor_id in enumerate(np.asarray(gt.ids).tolist()):
            pulling_out = gt.classes[n] in VEHICLE_CLASSES and self._pulling_out(int(actor_id))
            hypotheses, keeps_likely = self._hypotheses(
                self._manoeuvre(int(actor_id), frame, c.pull_out_accel if pulling_out else None))
            max_speed = None
            if pulling_out and any(a > 0 for _, a in hypotheses):
                # How hard it goes on speeding up is uncertain: also at half the rate.
                hypotheses += [(w, a / 2) for w, a in hypotheses if a > 0]
                max_speed, keeps_likely = max(c.pull_out_speed, float(speed[n])), False
            if not hypotheses:
                turn = self._recent_turn(int(actor_id), frame, lanes, bounds, obs.ego2world)
                if turn is not None:
                    hypotheses = [(min(turn, c.max_yaw_rate), 0.0)]
                    v = max(float(speed[n]), 1e-3)
                    tight = min(v / c.across_turn_radius, c.across_turn_lat_accel / v, c.max_yaw_rate)
                    if tight > hypotheses[0][0] + c.min_yaw_rate:
                        hypotheses.append((tight, 0.0))
            if not keeps_likely:
                unlikely.append(n)
            if hypotheses:
                # Its heading off the road's axis (either way along it), in [-pi/2, pi/2].
                off = float(wrap_angle(yaw_w[n] - frame.smooth_heading(frame.project(xy[n, 0])[0])))
                off = float(wrap_angle(off - np.pi)) if abs(off) > np.pi / 2 else off
            for w, a in hypotheses:
                hxy, hpsi = self._manoeuvre_track(xy[n, 0], float(yaw_w[n]), float(speed[n]), w, a, off,
                                                  max_speed)
                rows_xy.append(hxy)
                rows_psi.append(hpsi)
                actor.append(n)
        xy, psi, actor = np.stack(rows_xy), np.stack(rows_psi), np.array(actor)
        likely = np.ones(len(actor), dtype=bool)
        likely[unlikely] = False
        unlikely_cost = np.where(likely, 0.0, c.unlikely_conflict_cost)    # (R,)
        s, l = frame.project(xy)                                           # (R, K)
        dpsi = psi - frame.heading(s)                                      # (R, K)
        follows = self._follows_road(dpsi[:, 0], l[:, 0], lanes) & self._no_turn_within(frame, s)
        for r in np.flatnonzero(follows):
            s[r], l[r] = self._along_road(frame, xy[r], float(s[r, 0]), float(l[r, 0]))
            dpsi[r] = dpsi[r, 0] + (psi[r] - psi[r, 0])                    # its turn, relative to the road
        past_l = self._past_l(gt.ids, frame, l[:, 0])
        # (row, s, l, dpsi) of each lane-changing actor's track ending in a lane.
        changes = []
        for r, row_l in self._lane_changes(l, dpsi, follows, len(boxes), lanes, past_l):
            ended = np.abs(row_l - l[r]) > 1e-9                            # past the lane centre: straight
            changes.append((r, s[r], row_l, np.where(ended, 0.0, dpsi[r])))
        changes += self._through_road_changes(obs, frame, xy[:len(boxes)], psi[:len(boxes)],
                                              follows[:len(boxes)], lanes)
        if changes:
            rows = [r for r, *_ in changes]
            s = np.concatenate([s, np.stack([row_s for _, row_s, _, _ in changes])])
            l = np.concatenate([l, np.stack([row_l for _, _, row_l, _ in changes])])
            dpsi = np.concatenate([dpsi, np.stack([row_dpsi for *_, row_dpsi in changes])])
            actor = np.concatenate([actor, actor[rows]])
            likely = np.concatenate([likely, np.ones(len(rows), dtype=bool)])
            unlikely_cost = np.concatenate([unlikely_cost, np.zeros(len(rows))])
            likely[rows] = False
            unlikely_cost[rows] = np.maximum(unlikely_cost[rows], c.drift_on_cost)
        half_l, half_w = boxes[actor, 3:4] / 2, boxes[actor, 4:5] / 2
        along = np.abs(half_l * np.cos(dpsi)) + np.abs(half_w * np.sin(dpsi))
        across = np.abs(half_l * np.sin(dpsi)) + np.abs(half_w * np.cos(dpsi))
        v_along = np.gradient(s, PLAN_DT, axis=1)
        steady = np.bincount(actor, minlength=len(boxes))[actor] == 1     # one track: no manoeuvre seen
        return {"s": s, "l": l, "along": along, "across": across, "v_along": v_along, "actor": actor,
                "likely": likely, "unlikely_cost": unlikely_cost, "steady": steady}

    def _straight_on_frame(self, frame: RouteFrame, s0: float) -> RouteFrame | None:
        """Where the route turns off at a junction ahead of the car (at s0), the road it
        is on going straight on: the route up to the turn, then its tangent there for 200 m
        (None without such a turn ahead). Lanes and offsets are the route's (every road of a
        world has the same lanes, RoadLanes)."""
        turns = self._junction_turns(frame)
        if not turns.size or turns.min() <= s0:
            return None
        # A little before the turn (the smoothed curvature rises a segment early): the
        # straight approach's own heading there, not the turn's first.
        s_turn = float(turns.min()) - 3.0
        corner = frame.position(s_turn)
        h = float(frame.heading(s_turn))
        far = corner + 200.0 * np.array([np.cos(h), np.sin(h)])
        return RouteFrame(np.concatenate([frame.points[frame.s < s_turn - 1e-6], corner[None], far[None]]))

    def _through_road_changes(self, obs: Observation, frame: RouteFrame, xy: np.ndarray, psi: np.ndarray,
                              follows: np.ndarray, lanes: RoadLanes
                              ) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """(row, s, l, dpsi) (K,) in route coordinates, like _lane_changes' tracks, for the
        oncoming actors ahead on the road that goes straight on where the route turns off
        at a junction (_straight_on_frame) that move across that road's lanes: the same
        track, ending at the centre of the lane it moves into, read in that road's
        coordinates. Such an actor is no route-follower (_no_turn_within), and its straight
        line laid into the route's turn sweeps across every lane: a car drifting into the
        ego's lane ahead of a left turn was predicted to cross it and leave the road, and
        the expert braked to let it, in its path (vfr-0026). xy (N, K, 2) world, psi (N, K)
        world headings of rows 0..N-1 (velocity kept), follows (N,) the route-frame reading."""
        c = self.cfg
        pos, _ = ego_pose(obs)
        s0 = float(frame.project(pos)[0])
        road = self._straight_on_frame(frame, s0)
        if road is None:
            return []
        s_r, l_r = road.project(xy)                                        # (N, K)
        dpsi_r = psi - road.heading(s_r)                                   # (N, K)
        oncoming = (np.cos(dpsi_r[:, 0]) < -np.cos(np.radians(c.road_follow_max_angle_deg))) \
            & (np.abs(l_r[:, 0]) < road_follow_reach(lanes, c.road_follow_max_offset)) \
            & (s_r[:, 0] > s0) & ~follows
        picked = np.flatnonzero(oncoming)
        if not picked.size:
            return []
        ids = np.asarray(obs.ground_truth.ids)[picked]
        past = self._past_l(ids, road, l_r[picked, 0])
        out = []
        for m, row_l in self._lane_changes(l_r[picked], dpsi_r[picked], np.ones(len(picked), dtype=bool),
                                           len(picked), lanes, past):
            n = int(picked[m])
            ended = np.abs(row_l - l_r[n]) > 1e-9
            world = road.position(s_r[n], row_l)                           # (K, 2)
            heading = np.where(ended, road.heading(s_r[n]) + np.pi, psi[n])
            s_new, l_new = frame.project(world)
            out.append((n, s_new, l_new, heading - frame.heading(s_new)))
        return out

    def _past_l(self, ids, frame: RouteFrame, l_now: np.ndarray) -> np.ndarray:
        """(N,) each actor's lateral offset (m) at its oldest remembered state (up to
        manoeuvre_window_s ago; l_now where there is none)."""
        out = np.array(l_now[:len(ids)], dtype=float)
        for n, actor_id in enumerate(np.asarray(ids).tolist()):
            h = self._history.get(int(actor_id), [])
            if len(h) > 1:
                out[n] = float(frame.project(np.array(h[0][1:3]))[1])
        return out

    def _lane_changes(self, l: np.ndarray, dpsi: np.ndarray, follows: np.ndarray, n_actors: int,
                      lanes: RoadLanes, past_l: np.ndarray | None = None) -> list[tuple[int, np.ndarray]]:
        """(row, l (K,)) for each actor following the road that moves across it at
        lane_change_lat_speed or more (rows 0..n_actors-1, their velocity kept): the same
        track with its lateral motion ending at the centre of the lane it moves into: the
        next centre ahead of it, or one it crossed since past_l (N,) (other than the centre
        of the lane it was clearly in then) and is still settling past. A car veering
        across a lane is changing lanes, and ends in a lane: the straight line of its
        velocity kept, across every lane, becomes the less likely track (an overtaking car
        coming back into the ego's lane was predicted to go on into the ego's escape lane,
        and the expert stopped where the car then hit it; a car drifting into the ego's
        lane, a little past its centre, was predicted to go on into the lane the ego had
        moved to)."""
        centres = np.array(sorted((*lanes.own_lanes_l, *lanes.oncoming_lanes_l)))
        settle = self.cfg.lane_settle_fraction * lanes.lane_width
        out = []
        for r in np.flatnonzero(follows[:n_actors]):
            rate = (l[r, 1] - l[r, 0]) / PLAN_DT                           # m/s across the road
            if abs(rate) < self.cfg.lane_change_lat_speed:
                continue
            ahead = centres[centres > l[r, 0] - 0.05] if rate > 0 else centres[centres < l[r, 0] + 0.05]
            if past_l is not None:
                lo, hi = sorted((float(past_l[r]), float(l[r, 0])))
                # The centre of the lane it was in then (within a quarter lane of it), if any.
                left = centres[np.abs(centres - past_l[r]) < lanes.lane_width / 4]
                crossed = centres[(centres > lo) & (centres < hi) & (np.abs(centres - l[r, 0]) < settle)
                                  & ~np.isin(centres, left)]
                if crossed.size:
                    ahead = crossed
            if not ahead.size:   # beyond the outermost lane: leaving the road, nothing to end in
                continue
            end = float(ahead.min() if rate > 0 else ahead.max())
            out.append((int(r), np.minimum(l[r], end) if rate > 0 else np.maximum(l[r], end)))
        return out

    def _passing_offsets(self, tracks: dict[str, np.ndarray] | None, s0: float,
                         lane_offsets: tuple[float, ...]) -> list[float]:
        """Lateral targets (m) that pass a standing actor ahead with just the margin: beside its
        left and its right edge, where that lies between the lane targets (a careful driver
        passing a car that pokes into its lane swerves as far as it needs, not a whole lane,
        and so spends less time over the centre line)."""
        if tracks is None:
            return []
        c = self.cfg
        half = c.ego_width / 2 + c.lat_margin + 0.1
        out = []
        standing = np.abs(tracks["v_along"]).max(axis=1) < 0.5                  # (R,)
        reach = c.horizon_s * max(self._cruise or 0.0, 5.0)                     # m
        ahead = (tracks["s"][:, 0] > s0) & (tracks["s"][:, 0] < s0 + reach)
        for r in np.flatnonzero(standing & ahead & tracks["likely"]):
            left = float((tracks["l"][r] + tracks["across"][r]).max()) + half
            right = float((tracks["l"][r] - tracks["across"][r]).min()) - half
            if 0.5 < left < max(lane_offsets):
                out.append(left)
            if min(lane_offsets) < right < -0.5:
                out.append(right)
        return out

    def _follows_road(self, dpsi: np.ndarray, l: np.ndarray, lanes: RoadLanes) -> np.ndarray:
        """(N,) bool: the actor is on the road (or its pavements) and heads along it, either
        way; a careful driver expects such an actor to follow the road through its bends."""
        c = self.cfg
        return (np.abs(np.sin(dpsi)) < np.sin(np.radians(c.road_follow_max_angle_deg))) \
            & (np.abs(l) < road_follow_reach(lanes, c.road_follow_max_offset))

    def _junction_turns(self, frame: RouteFrame) -> np.ndarray:
        """Stations (m, segment midpoints) where the route bends sharper than
        junction_turn_radius: its junction turns (empty for none)."""
        curvature = _route_curvature(frame)
        if curvature is None:
            return np.zeros(0)
        mid, kappa = curvature
        return mid[kappa > 1.0 / self.cfg.junction_turn_radius]

    def _no_turn_within(self, frame: RouteFrame, s: np.ndarray) -> np.ndarray:
        """(R,) bool: the route has no junction turn (curvature above 1 / junction_turn_radius)
        within a track's stations s (R, K) and 10 m beyond them in its direction of travel.
        Where the route turns off at a junction ahead of an actor, the road it is on goes on
        straight: laid along the route's turn, a bus going straight on in the lane beside
        the ego was read as turning with it, and the ego cut across its path. A turn behind
        the actor is a junction it has come through: the road ahead of it is the ego's (a
        truck through the junction the ego turns off at, drifting into the ego's lane and
        read on its straight line, was predicted to cross the lane and leave it, and the
        ego stopped in its path)."""
        turns = self._junction_turns(frame)
        if not turns.size:
            return np.ones(len(s), dtype=bool)
        forward = s[:, -1] >= s[:, 0]
        lo = np.where(forward, s.min(axis=1), s.min(axis=1) - 10.0)
        hi = np.where(forward, s.max(axis=1) + 10.0, s.max(axis=1))
        return ~((turns[None, :] >= lo[:, None]) & (turns[None, :] <= hi[:, None])).any(axis=1)

    @staticmethod
    def _along_road(frame: RouteFrame, xy: np.ndarray, s_a: float, l_a: float
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Route coordinates (K,), (K,) of an actor's predicted world track xy (K, 2) from
        (s_a, l_a), the route coordinates of xy[0], read
        relative to the road: the displacement from xy[0], split into the road's tangent and
        normal at the actor's station, is laid along the bending road (arc length along the
        actor's offset line) instead of along a straight line. A constant-velocity track is
        a straight line in the world: on a bend, read in the world, an oncoming car in its
        own lane would cut across the ego's lane within seconds."""
        h = float(frame.smooth_heading(s_a))
        d = xy - xy[0]                                                     # (K, 2)
        tangential = d @ np.array([np.cos(h), np.sin(h)])
        normal = d @ np.array([-np.sin(h), np.cos(h)])
        reach = float(np.abs(tangential).max()) * 2.0 + 10.0
        grid = np.arange(s_a - reach, s_a + reach + 1.0, 1.0)              # 1 m stations
        pts = frame.position(grid, l_a)
        # Arc length along the offset line; kept increasing where an offset inside a tight
        # turn folds (an actor's l there is far from any lane).
        step = np.maximum(np.linalg.norm(np.diff(pts, axis=0), axis=1), 0.1)
        arc = np.concatenate([[0.0], np.cumsum(step)])
        arc_a = float(np.interp(s_a, grid, arc))
        return np.interp(arc_a + tangential, arc, grid), l_a + normal

    def _boundaries(self, obs: Observation) -> np.ndarray | None:
        """Road-boundary segments (M, 2, 2) in the world frame."""
        gt = obs.ground_truth
        if gt is None:
            return None
        segs = []
        for poly, cls in zip(gt.map_polylines, gt.map_classes, strict=False):
            if cls == "road_boundary" and len(poly) >= 2:
                w = ego_to_world(obs.ego2world, np.asarray(poly, dtype=float)[:, :2])
                segs.append(np.stack([w[:-1], w[1:]], axis=1))
        return np.concatenate(segs, axis=0) if segs else None

    def _too_close(self, pts: np.ndarray, segs: np.ndarray, clearance: float) -> bool:
        """Whether any point (P, 2) lies within `clearance` (m) of a segment (M, 2, 2); only
        the segments whose bounding box comes that near the points' are measured."""
        lo, hi = pts.min(axis=0) - clearance, pts.max(axis=0) + clearance
        near = np.all(segs.max(axis=1) >= lo, axis=1) & np.all(segs.min(axis=1) <= hi, axis=1)
        return bool(near.any()) and float(self._distance_to_segments(pts, segs[near]).min()) < clearance

    @staticmethod
    def _distance_to_segments(p: np.ndarray, segs: np.ndarray) -> np.ndarray:
        """Distance (P,) from points (P, 2) to the nearest of segments (M, 2, 2)."""
        a, b = segs[None, :, 0], segs[None, :, 1]
        ab = b - a
        t = clip(np.sum((p[:, None] - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-9), 0, 1)
        d = np.linalg.norm(p[:, None] - (a + t[..., None] * ab), axis=-1)
        return d.min(axis=1)

    # ------------------------------------------------------------------ profiles
    def _speed_limit(self, frame: RouteFrame, s0: float, cruise: float, l0: float = 0.0,
                     curvature: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Allowed speed (K,) at route stations ahead of s0 (K,): the cruise speed, lowered
        where the car's path bends (v^2 |curvature| <= max_lat_accel) and ahead of such bends
        (reachable with curve_decel). The path is the route offset by l0 (m, left positive):
        its curvature is k / (1 - k l0) for the route's signed curvature k, so on the inside
        of a junction turn (an outer lane on a right turn) it is a third tighter. curvature:
        the route's signed _route_curvature, if the caller has it."""
        c = self.cfg
        if curvature is None:
            curvature = _route_curvature(frame, signed=True)
        if curvature is None:
            return np.array([s0, s0 + 1.0]), np.array([cruise, cruise])
        mid, signed = curvature
        kappa = np.abs(signed) / np.maximum(1.0 - signed * l0, 0.2)
        v_curve = np.minimum(cruise, np.sqrt(c.max_lat_accel / np.maximum(kappa, 1e-6)))
        # Backward pass: v(s) <= sqrt(v(s')^2 + 2 b (s' - s)) for every s' ahead.
        v = v_curve.copy()
        for i in range(len(v) - 2, -1, -1):
            v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * c.curve_decel * (mid[i + 1] - mid[i])))
        return mid, v

    @staticmethod
    def _stations(dist: np.ndarray, s0: float, l0: float,
                  curvature: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray:
        """Route stations past s0 (O, T+1) that distances dist (O, T+1, m along the car's
        path) reach on the route offset by l0: a route metre is (1 - k l0) m of that path
        (k the route's signed curvature), so the conflict checks see the car where the
        speeds it drives put it. dist itself off the bends or in the lane (l0 = 0)."""
        if curvature is None or l0 == 0.0:
            return dist
        mid, kappa = curvature
        stretch = np.maximum(1.0 - kappa * l0, 0.2)                          # (M,) path m per route m
        if np.abs(stretch - 1.0).max() < 1e-9:
            return dist
        grid = np.linspace(0.0, 1.5 * float(dist.max()) + 1.0, 301)          # (G,) stations past s0
        along = np.concatenate([[0.0], np.cumsum(np.diff(grid) * np.interp(s0 + grid[:-1], mid, stretch))])
        return np.interp(dist, along, grid)

    def _options(self, v0: float, a0: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per longitudinal option (O,): its deceleration (m/s^2; 0 for option 0, the cruise
        tracking), the speed it brakes down to (m/s), whether its braking sets in and eases
        off at brake_jerk, and its cost before any conflict (m/s^2 of braking). Options
        1..len(decels) brake to a standstill at once (what an emergency needs; the
        deceleration plus sudden_brake_cost, plus sudden_step_cost per m/s^2 that the step
        from the planned acceleration a0 exceeds sudden_free_step); then hold_decels x
        hold_speed_ratios slow to a fraction of v0 and keep it, which lets a crossing road
        user clear the lane without stopping (plus speed_loss_cost per fraction of v0 given
        up); then soft_decels brake to a standstill at a limited jerk (what the passengers
        feel: nuPlan's comfort bound on longitudinal jerk is 4.13 m/s^3)."""
        c = self.cfg
        rows = [(0.0, 0.0, False, 0.0)]                                   # (decel, floor, soft, extra cost)
        step_cost = [c.sudden_step_cost * max(0.0, a0 + d - c.sudden_free_step) for d in c.decels]
        rows += [(d, 0.0, False, c.sudden_brake_cost + sc) for d, sc in zip(c.decels, step_cost, strict=True)]
        rows += [(d, r * v0, True, c.speed_loss_cost * (1.0 - r))
                 for d in c.hold_decels for r in c.hold_speed_ratios]
        rows += [(d, 0.0, True, 0.0) for d in c.soft_decels]
        dec, floor, soft, extra = (np.array(col) for col in zip(*rows, strict=True))
        return dec, floor, soft, dec + extra

    def _profiles(self, v0: float, cruise: float, limit: tuple[np.ndarray, np.ndarray] | None = None,
                  s0: float = 0.0, a0: float = 0.0) -> np.ndarray:
        """Candidate s(t) (O, T+1) from s = 0: option 0 tracks the cruise speed under the
        route's speed limit, then constant decelerations. Option 0 starts from the
        acceleration a0 the car has now and changes it at most at cruise_jerk (a tracker
        that snaps from braking to max_accel jerks the passengers), and slows for a bend
        ahead with the deceleration that meets its limit there (a tracker of the limit at
        the car's own station lags it and enters the bend too fast)."""
        c = self.cfg
        n = int(round(c.horizon_s / c.dt))
        dec, floor, soft, _ = self._options(v0)
        out = np.zeros((len(dec), n + 1))
        v = np.full(len(dec), v0)
        s = np.zeros_like(v)
        a_prev = float(clip(a0, -c.decels[4], c.max_accel))
        a_soft = np.full(len(dec), a_prev)        # the jerk-limited options' acceleration
        # Loop invariants (the loop runs horizon_s / dt times a plan).
        cruising, neg_dec, step = dec == 0.0, -dec, c.brake_jerk * c.dt
        if limit is not None:
            # Stations of a bend ahead only: where the limit is the cruise speed, reaching it
            # early is no excess (that constraint held a car slowed for a crossing road user
            # to ~0.2 m/s^2 of acceleration, the far end of the route setting it).
            bend = limit[1] < cruise - 1e-6
            limit_sq = np.minimum(limit[1], cruise) ** 2
        for k in range(n):
            target = cruise if limit is None else min(cruise, float(np.interp(s0 + s[0], *limit)))
            a_cruise = c.cruise_gain * (target - v[0])
            if limit is not None:
                d = limit[0] - (s0 + s[0])
                ahead = (d > 1.0) & bend
                if ahead.any():
                    need = (limit_sq[ahead] - v[0] ** 2) / (2 * d[ahead])
                    a_cruise = min(a_cruise, float(need.min()))
            a_cruise = float(clip(a_cruise, -c.decels[4], c.max_accel))
            a_cruise = float(clip(a_cruise, a_prev - c.cruise_jerk * c.dt, a_prev + c.cruise_jerk * c.dt))
            a_prev = a_cruise
            a = np.where(cruising, a_cruise, neg_dec)
            # A jerk-limited option sets in and eases off at brake_jerk: toward its
            # deceleration, and no harder than lets it come back to 0 by the time it reaches
            # its speed (a standstill included).
            landing = -np.sqrt(2.0 * c.brake_jerk * np.maximum(v - floor, 0.0))
            a_soft = clip(np.maximum(neg_dec, landing), a_soft - step, a_soft + step)
            a = np.where(soft, a_soft, a)
            v_new = np.maximum(v + a * c.dt, np.minimum(floor, v))
            s = s + 0.5 * (v + v_new) * c.dt
            v = v_new
            out[:, k + 1] = s
        return out

    def _conflict_geometry(self, s_prof: np.ndarray, s0: float, tracks: dict[str, np.ndarray]
                           ) -> dict[str, np.ndarray]:
        """What _first_conflict measures that does not depend on the lateral path: the
        tracks at the profiles' times, the ego's stations and speeds, the longitudinal gaps
        and the stations beside each actor. A plan computes it once for all its candidates."""
        c = self.cfg
        t1 = s_prof.shape[1]
        times = np.arange(t1) * c.dt
        k = np.arange(tracks["s"].shape[1]) * PLAN_DT
        # (N, T) per key
        interp = {key: np.stack([np.interp(times, k, row) for row in tracks[key]])
                  for key in ("s", "l", "along", "across", "v_along")}
        s_ego = s0 + s_prof                                                   # (O, T) rear axle
        front, rear = c.ego_length - c.rear_overhang, c.rear_overhang
        centre = s_ego + (front - rear) / 2                                   # (O, T)
        v_ego = np.gradient(s_prof, c.dt, axis=1)                             # (O, T)
        sa = interp["s"][None]                                                # (1, N, T)
        closing = np.maximum(v_ego[:, None, :] - interp["v_along"][None], 0.0)
        ahead = sa >= centre[:, None, :]
        gap_lon = np.abs(sa - centre[:, None, :]) - c.ego_length / 2 - interp["along"][None]
        s_near = clip(sa, (s_ego - rear)[:, None, :], (s_ego + front)[:, None, :])
        return {"interp": interp, "centre": centre, "v_ego": v_ego, "closing": closing, "ahead": ahead,
                "gap_lon": gap_lon, "s_near": s_near}

    def _first_conflict(self, s_prof: np.ndarray, lpath, s0: float, tracks: dict[str, np.ndarray] | None,
                        curvature: tuple[np.ndarray, np.ndarray] | None = None,
                        lat_margin: float | None = None,
                        geometry: dict[str, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per profile (O,), the first time index of a footprint overlap with a likely track
        (tracks["likely"]), or -1; and the extra cost of the less likely tracks it overlaps
        (the largest of their tracks["unlikely_cost"], 0 for none) or, given the route's
        signed curvature (_route_curvature), of a tangent that meets a standing actor. The
        footprint keeps lat_margin beside the actors that show no manoeuvre (tracks["steady"];
        default: the config's lat_margin beside every actor): how a manoeuvring one goes on
        is less certain. geometry: _conflict_geometry of these profiles and tracks, if the
        caller has it."""
        o = s_prof.shape[0]
        if tracks is None:
            return np.full(o, -1), np.zeros(o)
        c = self.cfg
        g = geometry if geometry is not None else self._conflict_geometry(s_prof, s0, tracks)
        interp, v_ego, ahead, gap_lon = g["interp"], g["v_ego"], g["ahead"], g["gap_lon"]
        la = interp["l"][None]                                                # (1, N, T)
        gap_lat = np.abs(la - lpath(g["s_near"])) - c.ego_width / 2 - interp["across"][None]
        # Passing: keep a lateral margin while beside or close. Following: an actor in the
        # ego's path ahead needs a distance that grows with the closing speed.
        margin = c.lat_margin if lat_margin is None else \
            np.where(tracks["steady"], lat_margin, c.lat_margin)[None, :, None]
        passing = (gap_lon < c.lon_margin) & (gap_lat < margin)
        following = ahead & (gap_lat < 0.2) & (gap_lon < c.follow_margin + c.headway_s * g["closing"])
        overlap = passing | following
        # Standing still in the path of an oncoming actor is no refuge, however far beyond
        # the horizon it meets the car: the stop counts as meeting it at the horizon's end.
        stopped = v_ego[:, -1] < 0.5                                          # (O,)
        oncoming = ahead[:, :, -1] & (gap_lat[:, :, -1] < 0.2) & (interp["v_along"][None, :, -1] < -0.5)
        overlap[:, :, -1] |= stopped[:, None] & oncoming
        hit = overlap[:, tracks["likely"]].any(axis=1)                       # (O, T)
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), -1)
        crossed = overlap.any(axis=2)                                         # (O, N)
        extra = (crossed * tracks["unlikely_cost"][None]).max(axis=1)         # (O,)
        if curvature is not None:   # a cost, not a conflict: it must never stall the car
            tangent = self._tangent_conflict(curvature, lpath, g)
            extra = np.maximum(extra, c.tangent_cost * tangent[:, tracks["likely"]].any(axis=(1, 2)))
        return first, extra

    def _tangent_geometry(self, curvature: tuple[np.ndarray, np.ndarray], g: dict[str, np.ndarray]
                          ) -> dict[str, np.ndarray]:
        """What _tangent_conflict measures that does not depend on the lateral path, from the
        route's signed curvature and the _conflict_geometry g (stored in g, once per plan)."""
        if "tangent" not in g:
            c = self.cfg
            mid, kappa = curvature                                             # the route's, signed
            centre, interp = g["centre"], g["interp"]
            k_ego = np.interp(centre, mid, kappa)[:, None, :]                   # (O, 1, T) 1/m
            d = interp["s"][None] - centre[:, None, :]                          # (O, N, T) m ahead
            standing = np.abs(interp["v_along"][None]) < 0.5                    # (1, N, T)
            reach = (d > 0) & (g["gap_lon"] < g["v_ego"][:, None, :] * c.ttc_horizon_s)
            g["tangent"] = {"d": d, "bend": 0.5 * k_ego * d**2, "candidates": standing & reach,
                            "behind": centre - 0.5, "before": centre + 0.5}
        return g["tangent"]

    def _tangent_conflict(self, curvature, lpath, g: dict[str, np.ndarray]) -> np.ndarray:
        """(O, N, T) bool: a standing actor ahead within ttc_horizon_s that the car's straight
        tangent would run into (an option that does costs tangent_cost). In route coordinates
        the tangent at the car's centre is l(d) = l + l' d - curvature d^2 / 2 at a distance d
        ahead: on a bend it leaves the lane toward the outside, and while the car steers back
        into its lane it points across it. The time-to-collision score (nuPlan's, which moves
        the ego on at its velocity) fails a car that passes a stopped one with the lateral
        margin alone there; a careful driver passes wider or slower."""
        c = self.cfg
        tg = self._tangent_geometry(curvature, g)
        centre, interp = g["centre"], g["interp"]
        l_ego = lpath(centre)[:, None, :]                                   # (O, 1, T) m
        slope = (lpath(tg["before"]) - lpath(tg["behind"]))[:, None, :]     # (O, 1, T) dl/ds over 1 m
        d = tg["d"]
        l_tangent = l_ego + slope * d - tg["bend"]
        gap = np.abs(interp["l"][None] - l_tangent) - c.ego_width / 2 - interp["across"][None]
        return tg["candidates"] & (gap < c.tangent_margin)

    # ------------------------------------------------------------------ plan
    def plan(self, observation: Observation) -> Plan:
        c = self.cfg
        v0 = float(observation.ego_state.speed)
        if self._cruise is None:
            self._cruise = max(v0, 0.0)
        cruise = self._cruise
        frame = RouteFrame(observation.route)
        curvature = _route_curvature(frame, signed=True)
        pos, yaw = ego_pose(observation)
        s0, l0 = (float(x) for x in frame.project(pos))
        dl0, ddl0 = self._previous_slope(frame, s0)
        if self._return_start is not None and frame.project(self._return_start[0])[0] <= s0:
            self._target_l = self._return_start[1]   # the way back has begun: it is the target now
        self._remember(observation)
        lanes = road_lanes(observation)
        self._count_oncoming(float(observation.timestamp), l0, lanes.centre_line_l)
        bounds = self._boundaries(observation)
        tracks = self._actor_tracks(observation, frame, bounds)
        a0 = self._planned_accel(float(observation.timestamp))
        dist = self._profiles(v0, cruise, self._speed_limit(frame, s0, cruise, l0, curvature), s0, a0)
        s_prof = self._stations(dist, s0, l0, curvature)                  # (O, T+1) route stations
        v_ref = max(v0, cruise, 3.0)
        option_costs = self._options(v0, a0)[3]
        geometry = None if tracks is None else self._conflict_geometry(s_prof, s0, tracks)

        def candidate(lt: float, length: float, evasive: bool,
                      back: tuple[float, float, float] | None = None, delay: float = 0.0):
            """(cost, lt, length, option, lpath, back, evasive, delay) of the lateral path to
            lt over length (and back, given (station, l, length) of a way back), beginning
            delay m ahead (the car keeping l0 until then, straight); None where it leaves
            the road."""
            slope, bend = (dl0, ddl0) if delay == 0.0 else (0.0, 0.0)

            def lpath(s):
                return _lateral_path(s, s0 + delay, l0, slope, lt, length, bend, back)
            if bounds is not None:
                ss = s0 + np.linspace(0.0, max(s_prof[0, -1], length) + c.ego_length, 40)
                pts = frame.position(ss, lpath(ss))
                if self._too_close(pts, bounds, c.ego_width / 2 + c.boundary_clearance):
                    return None
            first, unlikely_extra = self._first_conflict(s_prof, lpath, s0, tracks, curvature,
                                                         geometry=geometry)
            free = np.flatnonzero(first < 0)
            tight = 0.0
            if not free.size:   # no option keeps the margin: one that keeps a tight one
                first_t, extra_t = self._first_conflict(s_prof, lpath, s0, tracks, curvature,
                                                        lat_margin=c.tight_lat_margin, geometry=geometry)
                if (first_t < 0).any():
                    first, unlikely_extra, tight = first_t, extra_t, c.tight_cost
                    free = np.flatnonzero(first < 0)
            if free.size:   # the gentlest clear option, preferring one clear of every hypothesis
                v_end = np.diff(dist[free, -2:], axis=1)[:, 0] / c.dt
                costs = option_costs[free] + c.stop_cost * ((free > 0) & (v_end < 0.5)) \
                    + unlikely_extra[free]
                opt = int(free[np.argmin(costs)])
                cost = float(costs.min()) + tight
            else:   # nothing is clear: brake as hard as possible on the latest-conflict path,
                # less hard while also steering (the tyres' friction circle)
                opt = len(c.decels) if abs(lt - l0) < 0.5 else 1 + c.decels.index(c.steer_brake_decel)
                cost = c.collision_cost - first.max() * c.dt
            cost += c.off_lane_cost * abs(lt) / lanes.lane_width
            if lt > lanes.centre_line_l:
                cost += c.oncoming_lane_cost
            # Time with the car's centre beyond the centre line over the horizon, on the
            # option's own speed profile (the driving-direction compliance counts it).
            over_s = c.dt * float(np.count_nonzero(lpath(s0 + s_prof[opt]) > lanes.centre_line_l))
            cost += c.oncoming_time_cost * over_s
            if over_s > 0:
                total = self._oncoming_s + over_s
                cost += c.oncoming_level_cost * sum(total > level for level in c.oncoming_levels_s)
            if evasive:
                cost += c.evasive_cost
            if abs(lt - self._target_l) > 0.1:
                cost += c.switch_cost
                # Turning back across the lane mid-manoeuvre, to the other side of where the
                # car is, throws away the room it has won (and the flip-flop cost crashes).
                if (lt - l0) * (self._target_l - l0) < 0 and abs(self._target_l - l0) > 0.5:
                    cost += c.reversal_cost
            return cost, lt, length, opt, lpath, back, evasive, delay

        candidates = []
        offsets = c.lane_offsets if c.lane_offsets is not None else lane_targets(lanes, c.kerb_side_offset)
        targets = [self._target_l] + [o for o in offsets if abs(o - self._target_l) > 0.1]
        targets += [o for o in self._passing_offsets(tracks, s0, offsets)
                    if min(abs(o - t) for t in targets) > 0.1]
        if min(abs(l0 - t) for t in targets) > 0.5:
            targets.append(l0)   # braking straight from where it is (emergencies mid-manoeuvre)
        for lt in targets:
            lengths = [(max(c.min_change_m, v_ref * c.comfort_change_s), False)]
            if abs(lt - l0) > 0.5:
                lengths.append((max(c.min_change_m, v_ref * c.evasive_change_s), True))
            for length, evasive in lengths:
                # Mid-manoeuvre the profile starts sloped: a length beyond 2.5 |dl| / |slope|
                # would overshoot the target lane (Hermite quintic), so shorten it.
                if dl0 * (lt - l0) > 1e-6:
                    length = float(clip(2.5 * abs(lt - l0) / abs(dl0), c.min_change_m, length))
                candidates.append(candidate(lt, length, evasive))
                if lt > lanes.centre_line_l and l0 < lanes.centre_line_l and abs(dl0) < 0.01 \
                        and abs(ddl0) < 1e-3:   # keeping a lane: the pass may begin later
                    candidates += [candidate(lt, length, evasive, delay=d) for d in c.pass_delays_m]
        candidates = [x for x in candidates if x is not None]
        # Beyond the centre line, a way back to the own lane once past the threat (what a
        # driver overtaking does): evaluated where the best path so far crosses the line or
        # none is clear, so that plans without such a detour are not slowed.
        best = min(candidates, key=lambda x: x[0]) if candidates else None
        if best is not None and (best[1] > lanes.centre_line_l or best[0] >= c.collision_cost / 2):
            for _, lt, length, _, _, _, evasive, delay in list(candidates):
                if lt <= lanes.centre_line_l:
                    continue
                for hold in c.return_holds_m:
                    if delay + length + hold >= s_prof[:, -1].max() + c.ego_length:
                        break   # it begins beyond every footprint: the same path
                    for back_len in (max(c.min_change_m, v_ref * c.comfort_change_s),
                                     max(c.min_change_m, v_ref * c.evasive_change_s)):
                        way_back = candidate(lt, length, evasive, (s0 + delay + length + hold, 0.0, back_len),
                                             delay)
                        if way_back is not None:
                            candidates.append(way_back)
        if not candidates:   # every path leaves the road (should not happen): stay and brake
            keep_len = max(c.min_change_m, v_ref * c.comfort_change_s)

            def lpath(s):
                return _quintic(s, s0, l0, dl0, self._target_l, keep_len, ddl0)
            candidates.append((c.collision_cost, self._target_l, 0.0, len(c.decels), lpath, None, False, 0.0))
        cost, lt, length, opt, lpath, back, _, delay = min(candidates, key=lambda x: x[0])
        # The lateral profile is anchored where it begins (delay m ahead, on the car's l0).
        if delay == 0.0:
            anchor, slope, bend = pos.copy(), dl0, ddl0
        else:
            anchor, slope, bend = frame.position(s0 + delay, l0), 0.0, 0.0
        back_rel = None if back is None else (back[0] - s0 - delay, back[1], back[2])
        self._prev_lateral = (anchor, l0, slope, lt, max(length, 1.0), bend, back_rel)
        self._return_start = None if back is None else (frame.position(back[0], lt), back[1])
        self._target_l = lt
        acc = np.gradient(np.gradient(dist[opt], c.dt), c.dt)
        self._prev_accel = (float(observation.timestamp), acc)
        self.last_choice = {"target_l": lt, "length": length, "option": opt, "cost": cost, "back": back_rel,
                            "delay": delay,
                            "candidates": [(x[0], x[1], x[2], x[3], x[5], x[7]) for x in candidates]}

        # The waypoints: the chosen option's distances along the chosen path itself (its
        # slope and offset included), so that the car drives the planned speeds.
        times = np.arange(dist.shape[1]) * c.dt
        d_wp = np.interp(PLAN_TIMES, times, dist[opt])                        # (T_PLAN,) m along the path
        grid = s0 + np.linspace(0.0, 1.5 * float(d_wp[-1]) + 1.0, 301)       # (G,) stations
        pts = frame.position(grid, lpath(grid))                              # (G, 2) world
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        s_wp = np.interp(d_wp, arc, grid)
        world = frame.position(s_wp, lpath(s_wp))
        return Plan(trajectory=world_to_ego(observation.ego2world, world))

    def _count_oncoming(self, t: float, l: float, centre_line_l: float) -> None:
        """Adds the time since the last plan that the car spent beyond the centre line to
        _oncoming_s, l (m) linear in between (a plan at an earlier time starts afresh)."""
        if self._last_l is not None and t < self._last_l[0] - 1e-9:
            self._oncoming_s = 0.0
        elif self._last_l is not None:
            t_prev, l_prev = self._last_l
            a, b = l_prev - centre_line_l, l - centre_line_l
            if a > 0 and b > 0:
                self._oncoming_s += t - t_prev
            elif (a > 0) != (b > 0):
                self._oncoming_s += (t - t_prev) * max(a, b) / abs(b - a)
        self._last_l = (t, l)

    def _planned_accel(self, t: float) -> float:
        """The acceleration (m/s^2) the previous plan intended at time t (0 without one, or
        for a time before it)."""
        if self._prev_accel is None or t < self._prev_accel[0] - 1e-9:
            return 0.0
        t_prev, acc = self._prev_accel
        return float(np.interp(t - t_prev, np.arange(len(acc)) * self.cfg.dt, acc))

    def _previous_slope(self, frame: RouteFrame, s0: float) -> tuple[float, float]:
        """dl/ds (1) and d2l/ds2 (1/m) of the previous plan at s0. The new lateral profile
        starts with the slope and curvature the planner intended, not with the car's
        measured heading: feeding the tracking error back into the plan makes the car drift
        outwards in bends."""
        if self._prev_lateral is None:
            return 0.0, 0.0
        anchor, l0, dl0, lt, length, ddl0, back = self._prev_lateral
        s_anchor = float(frame.project(anchor)[0])
        if back is not None:
            back = (s_anchor + back[0], back[1], back[2])
        h = 0.25
        l_m, l_c, l_p = _lateral_path(np.array([s0 - h, s0, s0 + h]), s_anchor, l0, dl0, lt, length, ddl0,
                                      back)
        slope = float(clip((l_p - l_m) / (2 * h), -0.3, 0.3))
        curvature = float(clip((l_p - 2 * l_c + l_m) / h**2, -0.05, 0.05))
        return slope, curvature
