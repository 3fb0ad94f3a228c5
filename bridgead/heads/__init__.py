"""The plan-refinement heads: this testbed's additions after BridgeAD's mode selection.

bridgead.model is the paper's model; this package refines its chosen plan (stage.py) with
the speed, gate and swerve heads (config.py says what each does and which needs which),
all reading the model's outputs through one path frame (path_frame.py, inputs.py).
Their losses and labels live in bridgead.training (head_losses.py, speed_targets.py).
"""

from bridgead.heads.config import HEAD_NAMES, HeadsConfig, check_choice, select
from bridgead.heads.inputs import HeadInputs
from bridgead.heads.loading import ModelWithHeads, load_model_with_heads, save_model_with_heads
from bridgead.heads.stage import PlanHeads

__all__ = ["HEAD_NAMES", "HeadInputs", "HeadsConfig", "ModelWithHeads", "PlanHeads", "check_choice",
           "load_model_with_heads", "save_model_with_heads", "select"]
