"""Checkpoint format: {"format": "bridgead-checkpoint", "version": 1, "config" (plain dict),
"model" (state_dict), "meta" (plain dict)} -- the same file bridgead/training writes.

Everything in it is a tensor, dict, list, number or string, so `torch.load(path,
weights_only=True)` reads it. Loading checks the configuration and the parameters and
says precisely what does not match.
"""

from __future__ import annotations

from pathlib import Path

import torch

from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import BridgeADConfig

FORMAT = "bridgead-checkpoint"
VERSION = 1
# Fields that do not change the network's parameters or outputs at inference.
NON_ARCHITECTURE_FIELDS = frozenset({"name", "stage", "loss_weights", "dropout"})


def save_checkpoint(path: str | Path, model: BridgeAD, metadata: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
    torch.save({"format": FORMAT, "version": VERSION, "config": model.config.to_dict(), "model": state,
                "meta": dict(metadata or {})}, path)
    return path


def config_differences(expected: BridgeADConfig, found: BridgeADConfig,
                       ignore: frozenset[str] = frozenset()) -> list[str]:
    """Architecture fields whose values differ, as 'field: expected X, checkpoint has Y'."""
    a, b = expected.to_dict(), found.to_dict()
    skip = NON_ARCHITECTURE_FIELDS | ignore
    return [f"{k}: expected {a[k]!r}, checkpoint has {b[k]!r}" for k in a
            if k not in skip and a[k] != b.get(k)]


def read_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"BridgeAD checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"{path} is not a readable BridgeAD checkpoint: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a BridgeAD checkpoint (expected format {FORMAT!r})")
    if data.get("version", VERSION) != VERSION:
        raise ValueError(f"{path}: checkpoint version {data.get('version')!r}, expected {VERSION}")
    for key in ("config", "model"):
        if key not in data:
            raise ValueError(f"checkpoint {path} has no {key!r} entry")
    return data


def load_checkpoint(path: str | Path, config: BridgeADConfig | None = None,
                    device: str | torch.device = "cpu", ignore: frozenset[str] = frozenset()
                    ) -> tuple[BridgeAD, dict]:
    """Build the model the checkpoint describes and load its weights.

    config: when given, the checkpoint's architecture must equal it, apart from the fields
    in `ignore` (ValueError listing the differing fields otherwise). Returns (model in
    eval mode, metadata).
    """
    data = read_checkpoint(path)
    try:
        found = BridgeADConfig.from_dict(data["config"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"checkpoint {path} holds an invalid config: {exc}") from exc
    if config is not None:
        diffs = config_differences(config, found, ignore)
        if diffs:
            raise ValueError(f"checkpoint {path} does not match config {config.name!r}: " + "; ".join(diffs))
    model = BridgeAD(found)
    own = model.state_dict()
    state = data["model"]
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = [f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}" for k in sorted(set(own) & set(state))
             if tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or unexpected or wrong:
        raise ValueError(f"checkpoint {path} parameters do not match the model: missing {missing[:8]}, "
                         f"unexpected {unexpected[:8]}, wrong shape {wrong[:8]}")
    model.load_state_dict(state)
    model.to(device).eval()
    return model, dict(data.get("meta") or data.get("metadata") or {})
