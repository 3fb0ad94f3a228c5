"""The model with its plan-refinement heads, from one checkpoint file, heads chosen at run time."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from bridgead.heads.config import HEAD_NAMES, HeadsChoice, HeadsConfig, select
from bridgead.heads.stage import PlanHeads
from bridgead.model.bridgead import BridgeAD
from bridgead.model.checkpoint import (
    checkpoint_meta,
    load_state_exactly,
    model_from_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from bridgead.model.config import BridgeADConfig


class ModelWithHeads(nn.Module):
    """BridgeAD, then the heads stage on its outputs (heads None: the paper's plan).
    reset_memory clears the model's memory and the heads' last frame together."""

    def __init__(self, model: BridgeAD, heads: PlanHeads | None = None) -> None:
        super().__init__()
        self.model = model
        self.heads = heads

    @property
    def config(self) -> BridgeADConfig:
        return self.model.config

    def reset_memory(self, mask: torch.Tensor | None = None) -> None:
        if mask is not None:
            mask = torch.as_tensor(mask, dtype=torch.bool).reshape(-1)
        self.model.reset_memory(mask)
        if self.heads is not None:
            self.heads.reset(mask)

    def forward(self, images: torch.Tensor, intrinsics: torch.Tensor, cam2ego: torch.Tensor,
                ego2world: torch.Tensor, timestamp: torch.Tensor, ego_status: torch.Tensor,
                command: torch.Tensor) -> dict:
        out = self.model(images, intrinsics, cam2ego, ego2world, timestamp, ego_status, command)
        return out if self.heads is None else self.heads(out, ego_status, ego2world, timestamp)


def checkpoint_heads(data: dict, source: str) -> HeadsConfig | None:
    """The heads config a read_checkpoint dict holds (None: no heads)."""
    if data.get("heads") is None:
        return None
    try:
        config = HeadsConfig.from_dict(data["heads"]["config"])
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(f"{source} holds an invalid heads config: {exc}") from exc
    return config if config.names else None


def heads_from_checkpoint(data: dict, source: str, model_config: BridgeADConfig, choice: HeadsChoice = "all",
                          keep_margin: float | None = None, device: str | torch.device = "cpu"
                          ) -> PlanHeads | None:
    """The heads of a read_checkpoint dict narrowed to `choice` (config.select), with their
    weights, or None. keep_margin: the swerve head's run-time threshold (None: the
    checkpoint's); ValueError when the heads that run have no swerve head."""
    config = select(checkpoint_heads(data, source), choice, source)
    if keep_margin is not None and (config is None or not config.swerve):
        have = checkpoint_heads(data, source)
        where = "has no swerve head" if have is None or not have.swerve else "runs no swerve head"
        raise ValueError(f"a swerve keep margin ({keep_margin}) is given, but {source} {where}")
    if config is None:
        return None
    heads = PlanHeads(config, model_config, keep_margin)
    dropped = tuple(f"{name}." for name in HEAD_NAMES if not getattr(config, name))
    state = {k: v for k, v in data["heads"]["state"].items() if not k.startswith(dropped)}
    load_state_exactly(heads, state, f"{source} (heads)")
    return heads.to(device).eval()


def load_model_with_heads(path: str | Path, config: BridgeADConfig | None = None,
                          device: str | torch.device = "cpu", ignore: frozenset[str] = frozenset(),
                          heads: HeadsChoice = "all", keep_margin: float | None = None
                          ) -> tuple[ModelWithHeads, dict]:
    """The checkpoint's model (bridgead.model.checkpoint.load_checkpoint's checks) with the
    heads `heads` chooses ("all": the checkpoint's; "none": the paper's model; a list of
    HEAD_NAMES). Returns (ModelWithHeads in eval mode, metadata)."""
    data = read_checkpoint(path)
    source = f"checkpoint {path}"
    model = model_from_checkpoint(data, source, config, device, ignore)
    stage = heads_from_checkpoint(data, source, model.config, heads, keep_margin, device)
    return ModelWithHeads(model, stage).eval(), checkpoint_meta(data)


def save_model_with_heads(path: str | Path, model: BridgeAD, heads: PlanHeads | None,
                          metadata: dict | None = None) -> Path:
    """Write the model and its heads (their config as built: the keep margin is the config's)."""
    record = None if heads is None else {"config": heads.config.to_dict(), "state": heads.state_dict()}
    return save_checkpoint(path, model, metadata, record)
