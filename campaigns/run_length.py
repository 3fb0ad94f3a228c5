"""How long a campaign run lasts (DESIGN.md, "Scoring"): a run does not end while a threat
is unresolved.

A run ends at its first collision or at `duration_s`; past `duration_s` it goes on, the
planner still driving, until every target (actors with `target: true`) is resolved, at
most EXTENSION_CAP_S more. A collision in the extension counts like any other (with its
impact speed). Runs without a target (control) end at `duration_s`.

Resolved, in the ego route's coordinates (s, l) (docs/campaigns.md, "Run length"). At time
t let the ego's footprint (its four body corners) span s in [s_rear, s_front] and l in
[l_lo, l_hi]; the ego's path is the strip

    P(t) = {(s, l): s >= s_rear, l_lo - PATH_MARGIN_M <= l <= l_hi + PATH_MARGIN_M},

everything from the ego's rear bumper forward in its own lateral band widened by the
margin. A target's footprint (its box's four corners at its scripted pose) spans
[s_lo, s_hi] x [tl_lo, tl_hi]; it is in P(t) when s_hi >= s_rear and its l interval
overlaps the band. A target is resolved at t when its scripted footprint stays out of P(t)
at t and at every SAMPLE_DT_S step up to the end of the cap: it has *passed* (wholly behind
the ego's rear, s_hi < s_rear, and not closing in again) or it has *stopped* (or drives)
*clear* of the ego's path (its l interval outside the band for the rest of the window).
A target standing in the band ahead (a stationary obstacle the ego stopped for, a lead car
that stopped) is not resolved: such runs go on to the cap. Actors are scripted and never
react, so their future is exact; the ego's is not, which is why the check is repeated at
every control step with the ego where it is.
"""

from __future__ import annotations

import math

import numpy as np

from bridgead.planar import rectangle

EXTENSION_CAP_S = 6.0     # s past duration_s at most
PATH_MARGIN_M = 0.5       # m added on each side of the ego's lateral band
SAMPLE_DT_S = 0.05        # s between the samples of a target's scripted future


def extension_steps(world_dt: float) -> int:
    """Physics steps of the cap."""
    return int(round(EXTENSION_CAP_S / world_dt))


def _extents(route, corners: np.ndarray) -> tuple[float, float, float, float]:
    """(s_lo, s_hi, l_lo, l_hi), m, of world points (K, 2) in route coordinates."""
    sl = np.array([route.local_coordinates(p) for p in corners])
    return float(sl[:, 0].min()), float(sl[:, 0].max()), float(sl[:, 1].min()), float(sl[:, 1].max())


class ThreatWatch:
    """Whether any target of a world is unresolved (module docstring), for t in
    [t_from, t_to]: the targets' scripted footprints are sampled once, on first use."""

    def __init__(self, world, t_from: float, t_to: float):
        self.world, self.route = world, world.route
        self.targets = [tr for tr in world.tracks if tr.spec.target]
        self.t_from, self.t_to = float(t_from), float(t_to)
        self._times: np.ndarray | None = None
        self._boxes: np.ndarray | None = None       # (n_targets, T, 4): s_lo, s_hi, l_lo, l_hi

    def _sample(self) -> None:
        n = max(1, int(math.ceil((self.t_to - self.t_from) / SAMPLE_DT_S)))
        self._times = self.t_from + SAMPLE_DT_S * np.arange(n + 1)
        boxes = []
        for tr in self.targets:
            length, width, _ = tr.size
            poses = tr.pose_table(self._times)           # (T, 3): x, y, yaw
            boxes.append([_extents(self.route, rectangle(x, y, length, width, yaw)) for x, y, yaw in poses])
        self._boxes = np.array(boxes, dtype=float).reshape(len(self.targets), len(self._times), 4)

    def unresolved(self) -> bool:
        """True while some target's footprint, now or later in the window, enters the ego's path."""
        if not self.targets:
            return False
        if self._boxes is None:
            self._sample()
        t = float(self.world.time)
        s_rear, _, l_lo, l_hi = _extents(self.route, np.asarray(self.world.ego_footprint(), dtype=float))
        lo, hi = l_lo - PATH_MARGIN_M, l_hi + PATH_MARGIN_M
        now = np.array([[_extents(self.route, rectangle(a.x, a.y, a.length, a.width, a.yaw))
                         for a in self.world.actor_states() if a.target]]).reshape(1, -1, 4)
        later = self._boxes[:, self._times >= t - 1e-9]                  # (n, T', 4)
        boxes = np.concatenate([now.transpose(1, 0, 2), later], axis=1)  # (n, 1 + T', 4)
        inside = (boxes[..., 1] >= s_rear) & (boxes[..., 3] >= lo) & (boxes[..., 2] <= hi)
        return bool(inside.any())
