"""The safety layers and their factory (see the package docstring for the names)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from bridgead.interface import PLAN_DT, T_MOT, Observation, Plan
from campaigns.safety.rescore import (
    EgoFootprint,
    ModeCheck,
    RescoreParams,
    agent_boxes_over_plan,
    check_modes,
)
from controllers.interface import PredictedObstacle

SAFETY_NAMES = ("none", "rescore", "tracker", "rescore_tracker")


class SafetySpec(BaseModel):
    """The campaign file's `safety:` block (validated at the boundary; unknown keys are errors)."""

    model_config = ConfigDict(extra="forbid")
    name: Literal["none", "rescore", "tracker", "rescore_tracker"] = "none"
    score_threshold: float = Field(0.5, ge=0.0, le=1.0, description="detections below are ignored")
    dim_scale: float = Field(1.1, ge=1.0, le=3.0, description="ego footprint inflation in the mode check")
    static_dist_m: float = Field(0.5, ge=0.0, le=10.0)
    stop_decel_mps2: float = Field(6.0, gt=0.0, le=12.0, description="tracker: deceleration of the stop plan")
    obstacle_margin_m: float = Field(0.0, ge=0.0, le=5.0,
                                     description="tracker: added to obstacle length/width")


class SafetyLayer:
    """Base: a pass-through. Subclasses override `filter_plan` / `obstacles`."""

    name = "none"

    def __init__(self, spec: SafetySpec | None = None) -> None:
        self.spec = spec or SafetySpec()
        self.stats: dict[str, int] = {}
        self.reset()

    def reset(self) -> None:
        """Before every run: clears the per-run counters."""
        self.stats = {"plans": 0, "no_aux": 0, "mode_switches": 0, "all_modes_collide": 0, "stops": 0}

    def filter_plan(self, plan: Plan, observation: Observation) -> Plan:
        self.stats["plans"] += 1
        return plan

    def obstacles(self, plan: Plan, observation: Observation) -> list[PredictedObstacle] | None:
        return None


class NoSafety(SafetyLayer):
    name = "none"


class PostProcessSafety(SafetyLayer):
    """`rescore`, `tracker` or both, on the planner's aux outputs."""

    def __init__(self, spec: SafetySpec, ego: EgoFootprint | None = None) -> None:
        self.rescore = spec.name in ("rescore", "rescore_tracker")
        self.tracker = spec.name in ("tracker", "rescore_tracker")
        self.name = spec.name
        self.ego = ego or EgoFootprint.of_testbed_car()
        self.params = RescoreParams(score_threshold=spec.score_threshold, dim_scale=spec.dim_scale,
                                    static_dist_m=spec.static_dist_m)
        super().__init__(spec)

    def check(self, plan: Plan, observation: Observation) -> ModeCheck | None:
        aux = plan.aux
        if aux is None or aux.plan_modes is None or len(aux.plan_modes) == 0:
            return None
        return check_modes(aux, self.ego, self.params, candidates=command_candidates(aux, observation))

    def filter_plan(self, plan: Plan, observation: Observation) -> Plan:
        self.stats["plans"] += 1
        result = self.check(plan, observation)
        if result is None:
            self.stats["no_aux"] += 1
            return plan
        self.stats["all_modes_collide"] += int(result.all_collide)
        aux = plan.aux
        if self.tracker and result.all_collide:
            # No planning mode is free: stop along the path the planner chose.
            self.stats["stops"] += 1
            chosen = aux.chosen_mode if aux.chosen_mode is not None else result.chosen
            path = np.asarray(aux.plan_modes[chosen], dtype=float)
            stop = stop_along(path, observation.ego_state.speed, self.spec.stop_decel_mps2)
            return Plan(trajectory=stop, aux=aux)
        original = (aux.chosen_mode if aux.chosen_mode is not None
                    else int(np.argmax(aux.plan_scores)) if aux.plan_scores is not None else -1)
        if self.rescore and result.chosen != original:
            self.stats["mode_switches"] += 1
            new_aux = dataclasses.replace(aux, plan_scores=result.scores, chosen_mode=result.chosen)
            return Plan(trajectory=np.asarray(aux.plan_modes[result.chosen], dtype=float).copy(), aux=new_aux)
        return plan

    def obstacles(self, plan: Plan, observation: Observation) -> list[PredictedObstacle] | None:
        if not self.tracker:
            return None
        if plan.aux is None:
            return []
        boxes = agent_boxes_over_plan(plan.aux, T_MOT, self.params, include_start=True)  # (N, T_MOT+1, 5)
        return to_world_obstacles(boxes, observation.ego2world, observation.timestamp,
                                  self.spec.obstacle_margin_m)


def command_candidates(aux, observation: Observation) -> np.ndarray | None:
    """(M,) bool: the planning modes serving the observation's command, when the planner
    says which command each mode serves (SparseDrive re-scores within the command's modes)."""
    if aux.plan_mode_commands is None:
        return None
    commands = np.asarray(aux.plan_mode_commands).reshape(-1)
    if len(commands) != len(aux.plan_modes):
        raise ValueError(f"plan_mode_commands has {len(commands)} entries for {len(aux.plan_modes)} modes")
    mask = commands == observation.command.neuroncap_index
    return mask if mask.any() else None


def to_world_obstacles(boxes: np.ndarray, ego2world: np.ndarray, t0: float,
                       margin_m: float = 0.0) -> list[PredictedObstacle]:
    """Ego-frame boxes over time (N, K, 5), k-th at t0 + k * PLAN_DT -> world-frame obstacles."""
    rot = np.asarray(ego2world, dtype=float)[:2, :2]
    shift = np.asarray(ego2world, dtype=float)[:2, 3]
    heading = math.atan2(rot[1, 0], rot[0, 0])
    out = []
    times = t0 + PLAN_DT * np.arange(boxes.shape[1]) if len(boxes) else np.zeros(0)
    for box in boxes:
        xy = box[:, :2] @ rot.T + shift
        out.append(PredictedObstacle(t=times.copy(), xy=xy, yaw=box[:, 4] + heading,
                                     length=float(box[0, 2] + margin_m), width=float(box[0, 3] + margin_m)))
    return out


def stop_along(path: np.ndarray, speed: float, decel: float) -> np.ndarray:
    """(T, 2) waypoints at t = 0.5 ... T * 0.5 s braking at `decel` from `speed` along the
    polyline from the origin through `path` (extended straight past its end)."""
    pts = np.concatenate([np.zeros((1, 2)), np.asarray(path, dtype=float)], axis=0)
    seg = np.diff(pts, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    t = PLAN_DT * np.arange(1, len(path) + 1)
    v = max(float(speed), 0.0)
    s = np.where(t < v / decel, v * t - 0.5 * decel * t**2, v * v / (2 * decel))
    out = np.empty((len(path), 2))
    moving = np.nonzero(lengths > 1e-6)[0]
    last_dir = seg[moving[-1]] / lengths[moving[-1]] if len(moving) else np.array([1.0, 0.0])
    for k, sk in enumerate(s):
        if sk >= cum[-1]:
            out[k] = pts[-1] + (sk - cum[-1]) * last_dir
            continue
        i = int(np.searchsorted(cum, sk, side="right") - 1)
        frac = (sk - cum[i]) / lengths[i] if lengths[i] > 1e-9 else 0.0
        out[k] = pts[i] + frac * seg[i]
    return out


def build_safety(spec: dict[str, Any] | SafetySpec | None = None,
                 ego: EgoFootprint | None = None) -> SafetyLayer:
    """`safety: {name: ...}` -> a layer. pydantic ValidationError names a bad field."""
    if spec is None:
        parsed = SafetySpec()
    elif isinstance(spec, SafetySpec):
        parsed = spec
    else:
        parsed = SafetySpec.model_validate(dict(spec))
    if parsed.name == "none":
        return NoSafety(parsed)
    return PostProcessSafety(parsed, ego=ego)
