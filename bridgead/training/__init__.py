"""Training of the BridgeAD model: options, schedule, checkpoints, the two-stage trainer."""

from bridgead.training.options import TrainOptions
from bridgead.training.trainer import StageResult, Trainer, TrainingDiverged, train

__all__ = ["StageResult", "TrainOptions", "Trainer", "TrainingDiverged", "train"]
