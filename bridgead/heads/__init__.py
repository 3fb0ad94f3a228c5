"""The plan-refinement heads: this testbed's additions after BridgeAD's mode selection.

bridgead.model is the paper's model; this package refines its chosen plan (stage.py) with
the speed, gate and swerve heads (config.py says what each does and which needs which),
all reading the model's outputs through one path frame (inputs.py, path_frame.py);
loading.py builds the model with the heads a run chooses from one checkpoint. Their
losses and labels live in bridgead.training (head_losses.py, speed_targets.py).

Importing this package (and config.py) loads no torch: campaigns validate a heads choice
with it.
"""

from bridgead.heads.config import HEAD_NAMES, HeadsConfig, check_choice, parse_heads_option, select

__all__ = ["HEAD_NAMES", "HeadsConfig", "check_choice", "parse_heads_option", "select"]
