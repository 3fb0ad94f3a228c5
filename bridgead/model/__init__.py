"""The BridgeAD model in pure PyTorch (one file per part; see docs/model.md)."""

from bridgead.model.bridgead import BridgeAD
from bridgead.model.checkpoint import load_checkpoint, save_checkpoint
from bridgead.model.config import ABLATIONS, BridgeADConfig, apply_ablation, get_config

__all__ = ["ABLATIONS", "BridgeAD", "BridgeADConfig", "apply_ablation", "get_config", "load_checkpoint",
           "save_checkpoint"]
