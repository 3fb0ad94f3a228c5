"""The plan-refinement heads' settings: which heads a checkpoint has, and which run.

Heads (this testbed's additions, not the paper's; bridgead/heads/stage.py applies them):
- `speed`: how far along the chosen path the ego gets by each plan step (speed.py);
- `gate`: which detected agent blocks the path; the ego stops short of it (gate.py);
- `swerve`: which sideways shift of the chosen path to drive (swerve.py).
Dependencies: the gate and swerve heads need the speed head (the speed head times the
path; the gate caps that timing, the swerve head's shifted path is what it times).
`track_velocity` is a feature of the heads, not a head: they also read each agent's
velocity from its displacement since the last frame (displacement.py).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

HEAD_NAMES = ("speed", "gate", "swerve")
# A head -> the heads it needs.
NEEDS = {"gate": ("speed",), "swerve": ("speed",)}


@dataclass(frozen=True)
class HeadsConfig:
    speed: bool = False
    gate: bool = False
    swerve: bool = False
    track_velocity: bool = False
    hidden: int = 64                    # hidden width of every head's MLPs
    # The margin (logit units) by which a shifted path must beat the mode's own before the
    # swerve head takes it, as chosen after the fit (docs/training.md); a run-time
    # threshold: the planner's `swerve_keep_margin` overrides it without changing this.
    swerve_keep_margin: float = 0.0

    @property
    def names(self) -> tuple[str, ...]:
        """The heads present, in HEAD_NAMES order."""
        return tuple(name for name in HEAD_NAMES if getattr(self, name))

    def validate(self) -> HeadsConfig:
        """Raise ValueError naming the first inconsistent setting; return self."""
        problems = [f"the {head} head needs the {need} head" for head, needs in NEEDS.items()
                    if getattr(self, head) for need in needs if not getattr(self, need)]
        if self.track_velocity and not self.names:
            problems.append("track_velocity is a feature of the heads, and there is no head")
        if self.hidden < 1:
            problems.append(f"hidden must be >= 1, got {self.hidden}")
        if not math.isfinite(self.swerve_keep_margin):
            problems.append(f"swerve_keep_margin {self.swerve_keep_margin} must be a finite number")
        if problems:
            raise ValueError("invalid heads config: " + "; ".join(problems))
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> HeadsConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown heads config fields: {unknown}")
        return cls(**data).validate()


HeadsChoice = str | Sequence[str]


def check_choice(choice: HeadsChoice) -> tuple[str, ...] | str:
    """A run-time heads choice ("all" | "none" | a list of HEAD_NAMES) checked on its own:
    "all", "none", or the named heads in HEAD_NAMES order. ValueError naming an unknown
    head, a repeated one, or a head without the heads it needs."""
    if isinstance(choice, str):
        if choice in ("all", "none"):
            return choice
        raise ValueError(f"heads must be 'all', 'none' or a list of {', '.join(HEAD_NAMES)}; got {choice!r}")
    names = list(choice)
    unknown = [n for n in names if n not in HEAD_NAMES]
    if unknown:
        raise ValueError(f"unknown head(s) {', '.join(map(repr, unknown))}; known: {', '.join(HEAD_NAMES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"heads {names} name a head twice")
    missing = [f"{head} needs {need}" for head in names for need in NEEDS.get(head, ()) if need not in names]
    if missing:
        raise ValueError(f"heads {names}: " + "; ".join(missing) + " (the speed head times the path)")
    if not names:
        return "none"
    return tuple(n for n in HEAD_NAMES if n in names)


def parse_heads_option(text: str) -> HeadsChoice:
    """A command-line heads option: "all", "none" or a comma-separated list of head names,
    checked (check_choice)."""
    text = text.strip()
    choice = text if text in ("all", "none") else [part.strip() for part in text.split(",") if part.strip()]
    check_choice(choice)
    return choice


def select(available: HeadsConfig | None, choice: HeadsChoice, source: str = "the checkpoint"
           ) -> HeadsConfig | None:
    """The heads to run: `available` (the checkpoint's; None: it has none) narrowed to
    `choice` ("all": all of them; "none": None; a list: those). ValueError for a bad choice
    or a head that `source` lacks."""
    checked = check_choice(choice)
    if checked == "none" or (checked == "all" and available is None):
        return None
    if checked == "all":
        return available
    have = available.names if available is not None else ()
    lacking = [n for n in checked if n not in have]
    if lacking:
        raise ValueError(f"{source} has no {', '.join(lacking)} head "
                         f"(it has: {', '.join(have) or 'no heads'})")
    return dataclasses.replace(available, **{n: n in checked for n in HEAD_NAMES}).validate()
