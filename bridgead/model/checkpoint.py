"""Checkpoint format: {"format": "bridgead-checkpoint", "version": 2, "config" (the model's,
plain dict), "model" (its state_dict), "heads" (None, or {"config": the plan-refinement
heads' config (bridgead.heads.HeadsConfig.to_dict), "state": their state_dict}), "meta"
(plain dict)} -- the same file bridgead/training writes.

Everything in it is a tensor, dict, list, number or string, so `torch.load(path,
weights_only=True)` reads it. Loading checks the configuration and the parameters and
says precisely what does not match.

Version 1 (the shipped bridgead/checkpoints/bridgead_cpu.pt) kept the heads inside the
model: their switches were `plan_*` fields of the model config and their weights
`speed_profile.*`, `speed_profile_capped.*`, `swerve.*` of its state. `upgrade_v1` is
the one conversion from it, and the only place that still names those fields; it
refuses a checkpoint that used an experiment since deleted (docs/experiments.md: the code
last existed at commit fc8d675).
"""

from __future__ import annotations

from pathlib import Path

import torch

from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import BridgeADConfig

FORMAT = "bridgead-checkpoint"
VERSION = 2
# Fields that do not change the network's parameters or outputs at inference.
NON_ARCHITECTURE_FIELDS = frozenset({"name", "stage", "loss_weights", "dropout"})
DELETED_AT = "fc8d675"


def checkpoint_record(config: dict, state: dict[str, torch.Tensor], meta: dict | None = None,
                      heads: dict | None = None) -> dict:
    """The dict a checkpoint file holds: the model's config and state (on the CPU), the
    heads' {"config", "state"} or None, and the metadata."""
    def cpu(s: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: v.detach().to("cpu").clone() for k, v in s.items()}
    return {"format": FORMAT, "version": VERSION, "config": config, "model": cpu(state),
            "heads": (None if heads is None
                      else {"config": dict(heads["config"]), "state": cpu(heads["state"])}),
            "meta": dict(meta or {})}


def save_checkpoint(path: str | Path, model: BridgeAD, metadata: dict | None = None,
                    heads: dict | None = None) -> Path:
    """Write the model (and heads: {"config": dict, "state": state_dict}, or None)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(checkpoint_record(model.config.to_dict(), model.state_dict(), metadata, heads), path)
    return path


def config_differences(expected: BridgeADConfig, found: BridgeADConfig,
                       ignore: frozenset[str] = frozenset()) -> list[str]:
    """Architecture fields whose values differ, as 'field: expected X, checkpoint has Y'."""
    a, b = expected.to_dict(), found.to_dict()
    skip = NON_ARCHITECTURE_FIELDS | ignore
    return [f"{k}: expected {a[k]!r}, checkpoint has {b[k]!r}" for k in a
            if k not in skip and a[k] != b.get(k)]


# --- version 1 -------------------------------------------------------------------------------
# Its fields for the heads and for experiments since deleted, with their values when unused.
_V1_REMOVED = {"plan_score_loss": "focal", "plan_score_temperature": 0.5, "plan_clearance_score": False,
               "plan_clearance_brake": False, "plan_speed_head": False, "plan_speed_capped_head": False,
               "plan_head_track_velocity": False, "plan_limit_gate": False, "plan_swerve_head": False,
               "plan_swerve_keep_margin": 0.0}
# Its heads' state-dict prefixes -> the heads stage's.
_V1_HEAD_PREFIXES = {"speed_profile.": "speed.", "speed_profile_capped.": "gate.", "swerve.": "swerve."}


def upgrade_v1(data: dict, source: str = "checkpoint") -> dict:
    """A version-1 checkpoint dict -> the same checkpoint in version 2 (model config without
    the head fields, the heads' config and state apart). ValueError naming a deleted
    experiment the checkpoint used."""
    config = dict(data["config"])
    old = {k: config.pop(k, default) for k, default in _V1_REMOVED.items()}
    deleted = []
    if old["plan_clearance_score"]:
        deleted.append("the clearance score term (plan_clearance_score)")
    if old["plan_clearance_brake"]:
        deleted.append("the clearance brake (plan_clearance_brake)")
    if old["plan_speed_capped_head"] and not old["plan_limit_gate"]:
        deleted.append("the limit head (plan_speed_capped_head without plan_limit_gate)")
    if old["plan_score_loss"] != "focal":
        deleted.append(f"the {old['plan_score_loss']!r} plan-score loss (plan_score_loss)")
    if deleted:
        raise ValueError(f"{source} used {', '.join(deleted)}: an experiment deleted after commit "
                         f"{DELETED_AT}; load it with that commit")
    if isinstance(config.get("loss_weights"), dict):
        config["loss_weights"] = {k: v for k, v in config["loss_weights"].items() if k != "plan_speed"}
    model_state, head_state = {}, {}
    for key, value in data["model"].items():
        prefix = next((p for p in _V1_HEAD_PREFIXES if key.startswith(p)), None)
        if prefix is None:
            model_state[key] = value
        else:
            head_state[_V1_HEAD_PREFIXES[prefix] + key[len(prefix):]] = value
    heads = None
    if old["plan_speed_head"] or old["plan_swerve_head"] or head_state:
        heads = {"config": {"speed": bool(old["plan_speed_head"]),
                            "gate": bool(old["plan_speed_capped_head"] and old["plan_limit_gate"]),
                            "swerve": bool(old["plan_swerve_head"]),
                            "track_velocity": bool(old["plan_head_track_velocity"]),
                            "hidden": int(config.get("embed_dims", BridgeADConfig.embed_dims)),
                            "swerve_keep_margin": float(old["plan_swerve_keep_margin"])},
                 "state": head_state}
    return {**data, "version": VERSION, "config": config, "model": model_state, "heads": heads}


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint file's dict in the current layout (version 1 upgraded)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"BridgeAD checkpoint {path} does not exist")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise ValueError(f"{path} is not a readable BridgeAD checkpoint: {exc}") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path} is not a BridgeAD checkpoint (expected format {FORMAT!r})")
    version = data.get("version", VERSION)
    if version not in (1, VERSION):
        raise ValueError(f"{path}: checkpoint version {version!r}, expected 1 or {VERSION}")
    for key in ("config", "model"):
        if key not in data:
            raise ValueError(f"checkpoint {path} has no {key!r} entry")
    if version == 1:
        data = upgrade_v1(data, f"checkpoint {path}")
    data.setdefault("heads", None)
    return data


def model_from_checkpoint(data: dict, source: str, config: BridgeADConfig | None = None,
                          device: str | torch.device = "cpu", ignore: frozenset[str] = frozenset()
                          ) -> BridgeAD:
    """The model a read_checkpoint dict describes, with its weights, in eval mode on device.
    config: when given, the checkpoint's architecture must equal it, apart from the fields
    in `ignore` (ValueError listing the differing fields otherwise)."""
    try:
        found = BridgeADConfig.from_dict(data["config"])
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source} holds an invalid config: {exc}") from exc
    if config is not None:
        diffs = config_differences(config, found, ignore)
        if diffs:
            raise ValueError(f"{source} does not match config {config.name!r}: " + "; ".join(diffs))
    model = BridgeAD(found)
    load_state_exactly(model, data["model"], source)
    return model.to(device).eval()


def load_state_exactly(module: torch.nn.Module, state: dict[str, torch.Tensor], source: str) -> None:
    """Load state into module; ValueError naming missing, unexpected and wrongly shaped keys."""
    own = module.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    wrong = [f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}" for k in sorted(set(own) & set(state))
             if tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or unexpected or wrong:
        raise ValueError(f"{source} parameters do not match the model: missing {missing[:8]}, "
                         f"unexpected {unexpected[:8]}, wrong shape {wrong[:8]}")
    module.load_state_dict(state)


def checkpoint_meta(data: dict) -> dict:
    return dict(data.get("meta") or data.get("metadata") or {})


def load_checkpoint(path: str | Path, config: BridgeADConfig | None = None,
                    device: str | torch.device = "cpu", ignore: frozenset[str] = frozenset()
                    ) -> tuple[BridgeAD, dict]:
    """Build the model the checkpoint describes and load its weights (the paper's model
    alone; bridgead.heads.loading adds the heads). Returns (model in eval mode, metadata)."""
    data = read_checkpoint(path)
    return model_from_checkpoint(data, f"checkpoint {path}", config, device, ignore), checkpoint_meta(data)
