"""BridgeADPlanner: the BridgeAD model behind the `Planner` protocol (bridgead/interface.py).

It resizes the six images to the configuration's input size (scaling K to match), feeds
ego status and the command, runs the model and then the plan-refinement heads the run
chooses (bridgead.heads), keeps the model's memory queue and instance bank and the heads'
last frame across the frames of one run, clears them on reset(), and returns the plan with
its aux outputs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from bridgead.heads.config import HeadsChoice, check_choice
from bridgead.heads.loading import ModelWithHeads, load_model_with_heads
from bridgead.interface import ACTOR_CLASSES, CAMERA_NAMES, MAP_CLASSES, Observation, Plan, PlanAux
from bridgead.model import geometry as geo
from bridgead.model.bridgead import BridgeAD
from bridgead.model.config import VARIANT_FIELDS, BridgeADConfig, apply_ablation, get_config

DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "bridgead_cpu.pt"


class BridgeADPlanner:
    """Planner adapter. `config`: "cpu" | "paper" | a BridgeADConfig | None (the checkpoint's own).

    A checkpoint must match `config` (ValueError naming the fields otherwise); with a config
    name, its ablation switches and planning options (config.VARIANT_FIELDS) may differ (such
    a checkpoint runs as trained) unless `ablation` is given, which then must match too.
    checkpoint None loads the shipped default (bridgead/checkpoints/bridgead_cpu.pt) for
    the cpu configuration; without one it raises unless allow_random_init=True (tests).
    Aux outputs keep boxes and map elements whose score is at least `score_threshold`.
    `heads`: the plan-refinement heads that run (bridgead.heads): "all" (what the checkpoint
    has), "none" (the paper's model: the chosen planning mode) or a list of "speed", "gate",
    "swerve"; ValueError for an unknown name or a head the checkpoint lacks.
    `swerve_keep_margin` (None: the checkpoint's) is the swerve head's run-time threshold;
    ValueError where no swerve head runs.
    """

    name = "bridgead"
    privileged = False

    def __init__(self, checkpoint: str | Path | None = None, config: str | BridgeADConfig | None = "cpu",
                 device: str = "cpu", num_threads: int = 1, allow_random_init: bool = False,
                 ablation: str | None = None, score_threshold: float = 0.3, seed: int = 0,
                 swerve_keep_margin: float | None = None, heads: HeadsChoice = "all") -> None:
        check_choice(heads)              # a bad choice is refused before anything loads
        if num_threads < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads}")
        if str(device).startswith("cuda") and not torch.cuda.is_available():
            raise ValueError(f"device {device!r} requested but CUDA is not available")
        self.device = torch.device(device)
        self.num_threads = num_threads
        self.score_threshold = score_threshold
        torch.set_num_threads(num_threads)
        cfg = get_config(config) if isinstance(config, str) else config
        if cfg is not None and ablation is not None:
            cfg = apply_ablation(cfg, ablation)
        # The shipped checkpoint is the default of the named `cpu` config only: a config object
        # built by hand (other sizes, tests) has nothing shipped to load.
        if checkpoint is None and config in (None, "cpu") and DEFAULT_CHECKPOINT.is_file():
            checkpoint = DEFAULT_CHECKPOINT
        if checkpoint is not None:
            # A named base config accepts a checkpoint trained with other switches (ablations,
            # the planning options of VARIANT_FIELDS; the checkpoint's own are used); sizes and
            # everything else must match.
            ignore = VARIANT_FIELDS if isinstance(config, str) and ablation is None else frozenset()
            self.model, self.metadata = load_model_with_heads(checkpoint, cfg, self.device, ignore, heads,
                                                              swerve_keep_margin)
            self.checkpoint = Path(checkpoint)
        elif allow_random_init:
            if cfg is None:
                raise ValueError("config=None needs a checkpoint to take the configuration from")
            if heads not in ("all", "none") or swerve_keep_margin is not None:
                raise ValueError("an untrained model has no heads: heads and swerve_keep_margin "
                                 "need a checkpoint")
            torch.manual_seed(seed)
            self.model = ModelWithHeads(BridgeAD(cfg).to(self.device).eval()).eval()
            self.metadata = {"random_init": True, "seed": seed}
            self.checkpoint = None
        else:
            raise ValueError(f"no BridgeAD checkpoint given and no shipped default at {DEFAULT_CHECKPOINT}; "
                             "pass checkpoint=PATH (train one with the training command), or "
                             "allow_random_init=True to plan with untrained weights on purpose")
        self.config: BridgeADConfig = self.model.config

    def reset(self) -> None:
        self.model.reset_memory()

    # --- observation -> model inputs ------------------------------------------------
    def prepare(self, obs: Observation) -> tuple[torch.Tensor, ...]:
        """Model inputs for one observation, batch 1 (images resized, K scaled)."""
        cfg = self.config
        names = set(obs.images)
        if names != set(CAMERA_NAMES):
            raise ValueError(f"observation has cameras {sorted(names)}, "
                             f"expected exactly {list(CAMERA_NAMES)}")
        missing_cal = set(CAMERA_NAMES) - set(obs.calibration)
        if missing_cal:
            raise ValueError(f"observation calibration lacks cameras {sorted(missing_cal)}")
        dst = (cfg.image_width, cfg.image_height)
        images, intrinsics, cam2ego = [], [], []
        for cam in CAMERA_NAMES:
            img = np.asarray(obs.images[cam])
            if img.ndim != 3 or img.shape[2] != 3:
                raise ValueError(f"image {cam} has shape {img.shape}, expected (H, W, 3)")
            images.append(torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1))
            K, c2e = obs.calibration[cam]
            K = np.asarray(K, dtype=np.float64)
            if K.shape != (3, 3) or np.asarray(c2e).shape != (4, 4):
                raise ValueError(f"calibration of {cam} must be K (3, 3) and cam2ego (4, 4)")
            intrinsics.append(geo.scale_intrinsics(K, (img.shape[1], img.shape[0]), dst))
            cam2ego.append(np.asarray(c2e, dtype=np.float64))
        es = obs.ego_state
        status = geo.ego_status_vector(es.speed, es.yaw_rate, es.acceleration)
        if not np.all(np.isfinite(status)):
            raise ValueError("ego state contains NaN or infinite values")
        dev = self.device
        return (self._resize(images, dst).to(dev),
                torch.as_tensor(np.stack(intrinsics), dtype=torch.float32, device=dev)[None],
                torch.as_tensor(np.stack(cam2ego), dtype=torch.float32, device=dev)[None],
                torch.as_tensor(np.asarray(obs.ego2world, dtype=np.float64), device=dev)[None],
                torch.tensor([float(obs.timestamp)], dtype=torch.float64, device=dev),
                torch.as_tensor(status, device=dev)[None],
                torch.tensor([obs.command.neuroncap_index], dtype=torch.long, device=dev))

    @staticmethod
    def _resize(images: list[torch.Tensor], dst: tuple[int, int]) -> torch.Tensor:
        """(3, H_i, W_i) uint8 per camera -> (1, Cam, 3, H, W) float in [0, 1] at dst (W, H)."""
        out = []
        if len({tuple(t.shape) for t in images}) == 1:      # one call for all cameras of one size
            groups = [torch.stack(images)]
        else:
            groups = [t[None] for t in images]
        for batch in groups:
            x = batch.to(torch.float32, copy=True).div_(255.0)   # one float buffer, not two
            if (x.shape[-1], x.shape[-2]) != dst:
                x = F.interpolate(x, size=(dst[1], dst[0]), mode="bilinear", align_corners=False,
                                  antialias=True)
            out.append(x)
        return torch.cat(out)[None]

    # --- plan ---------------------------------------------------------------------------
    # inference_mode, not no_grad: the same values without autograd's per-op bookkeeping
    # (version counters, views), ~6 % of the forward on this CPU (docs/campaigns.md, Performance).
    @torch.inference_mode()
    def plan(self, observation: Observation) -> Plan:
        torch.set_num_threads(self.num_threads)
        out = self.model(*self.prepare(observation))
        return self._to_plan(out)

    def _to_plan(self, out: dict) -> Plan:
        def np_(x: torch.Tensor) -> np.ndarray:
            return x[0].detach().cpu().numpy()

        keep = np_(out["box_scores"]) >= self.score_threshold
        boxes = np_(out["boxes"]).astype(np.float64)
        map_cls_logits = out["map"][-1]["cls"][0]
        map_scores, map_labels = map_cls_logits.sigmoid().max(dim=-1)
        map_keep = (map_scores >= self.score_threshold).cpu().numpy()
        map_points = out["map"][-1]["points"][0].cpu().numpy().astype(np.float64)
        labels = np_(out["box_classes"])
        aux = PlanAux(
            boxes=boxes[keep, :7],
            box_scores=np_(out["box_scores"])[keep].astype(np.float64),
            box_classes=[ACTOR_CLASSES[int(c)] for c in labels[keep]],
            track_ids=np_(out["track_ids"])[keep].astype(np.int64),
            motion=np_(out["motion"])[keep].astype(np.float64),
            motion_scores=np_(torch.softmax(out["motion_scores"], dim=-1))[keep].astype(np.float64),
            plan_modes=np_(out["plan_modes"]).astype(np.float64),
            plan_scores=torch.sigmoid(out["plan_scores"][0]).cpu().numpy().astype(np.float64),
            chosen_mode=int(out["plan_mode_index"][0]),
            # modes are grouped by command: mode = command * plan_modes + j (NeuroNCAP indices)
            plan_mode_commands=np.repeat(np.arange(self.config.num_commands), self.config.plan_modes),
            map_polylines=[map_points[i] for i in np.flatnonzero(map_keep)],
            map_classes=[MAP_CLASSES[int(c)] for c in map_labels.cpu().numpy()[map_keep]],
            map_scores=map_scores.cpu().numpy()[map_keep].astype(np.float64),
        )
        plan = Plan(trajectory=np_(out["plan"]).astype(np.float64), aux=aux)
        plan.validate()
        return plan
