"""The plan-refinement stage: the heads applied to the model's chosen planning mode.

BridgeAD (bridgead.model) plans by command-based selection among its planning modes; this
stage, the testbed's addition, then refines that plan from the model's own outputs:
the swerve head may shift the path sideways, the speed head times the (shifted) path, the
gate head caps that timing where a detected agent blocks it, and the plan is the path
driven at those distances. Without the stage (`heads: none`) the plan is the paper's.
"""

from __future__ import annotations

import torch
from torch import nn

from bridgead.heads.config import HeadsConfig
from bridgead.heads.displacement import DisplacementTracker
from bridgead.heads.gate import GateHead
from bridgead.heads.inputs import HeadInputs, from_model_output
from bridgead.heads.path_frame import AgentEncoder, drive_along
from bridgead.heads.speed import SpeedHead
from bridgead.heads.swerve import SwerveHead
from bridgead.model.config import BridgeADConfig


class PlanHeads(nn.Module):
    """The heads of `config` for a model of `model_config`'s sizes. keep_margin: the swerve
    head's run-time threshold (None: config.swerve_keep_margin). State-dict keys: speed.*,
    gate.*, swerve.* (the displacement tracker has no parameters)."""

    def __init__(self, config: HeadsConfig, model_config: BridgeADConfig, keep_margin: float | None = None
                 ) -> None:
        super().__init__()
        self.config = config.validate()
        if not config.speed:
            raise ValueError(f"the heads stage needs the speed head (it times the path); got {config.names}")
        encoder = AgentEncoder(model_config.t_plan, model_config.num_classes, model_config.num_commands,
                               config.track_velocity)
        self.speed = SpeedHead(encoder, config.hidden)
        self.gate = GateHead(encoder, config.hidden) if config.gate else None
        self.swerve = SwerveHead(encoder, config.hidden) if config.swerve else None
        self.displacement = DisplacementTracker() if config.track_velocity else None
        self.keep_margin = float(config.swerve_keep_margin if keep_margin is None else keep_margin)

    def reset(self, mask: torch.Tensor | None = None) -> None:
        """Forget the last frame of all streams, or of those where mask (B,) is True."""
        if self.displacement is not None:
            self.displacement.reset(mask)

    def inputs(self, out: dict, ego_status: torch.Tensor) -> HeadInputs:
        """The heads' inputs from the model's outputs and its ego_status input (B, D)."""
        speed = ego_status.to(out["plan"].device).float()[:, 0]
        return from_model_output(out, speed, out["agent_valid"])

    def forward(self, out: dict, ego_status: torch.Tensor, ego2world: torch.Tensor, timestamp: torch.Tensor
                ) -> dict:
        """BridgeAD's outputs and three of its inputs -> the outputs with "plan" refined and
        plan_path (B, T, 2) the chosen mode, plan_progress (B, T) m what the plan drives,
        plan_progress_speed (B, T) m the speed head's, plan_progress_limit (B, T) m the gate
        head's (+inf: nothing blocks; None: no gate head), plan_lateral_offset (B,) m left the
        swerve head's shift (None: no swerve head)."""
        dev = out["plan"].device
        inputs = self.inputs(out, ego_status)
        if self.displacement is not None:
            velocity, tracked = self.displacement(inputs.agent_xy, inputs.agent_velocity, ego2world.to(dev),
                                                  timestamp.to(dev))
            inputs = inputs.replace(agent_track_velocity=velocity, agent_tracked=tracked)
        lateral = None
        if self.swerve is not None:
            path, lateral = self.swerve(inputs, self.keep_margin)
            inputs = inputs.replace(path=path)
        progress = progress_speed = self.speed(inputs)
        limit = None
        if self.gate is not None:
            limit = self.gate(inputs)
            progress = torch.minimum(progress_speed, limit)
        return {**out, "plan": drive_along(inputs.path, progress), "plan_path": out["plan"],
                "plan_progress": progress, "plan_progress_speed": progress_speed,
                "plan_progress_limit": limit, "plan_lateral_offset": lateral}
