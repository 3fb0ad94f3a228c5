"""BridgeAD (Zhang et al., CVPR 2025): the top module.

images -> ImageEncoder -> DetectionDecoder (instance bank: tracking) -> Mot2DetFusion
       -> MapDecoder -> AgentInteraction ([objects; ego] with the map)
       -> MotionModule (history-enhanced) -> PlanningModule (history-enhanced, Mot2Plan)
       -> command-based selection; the memory queue caches Q_mot and Q_plan per stream.

Shapes: B streams, Cam 6 cameras, N object queries, Nm map queries, M motion modes,
Mp planning queries (plan_modes x 3 commands), T_mot, T_plan, C channels.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from bridgead.interface import PLAN_DT
from bridgead.model import geometry as geo
from bridgead.model.agent_queue import AgentQueue
from bridgead.model.backbone import ImageEncoder, load_torchvision_resnet
from bridgead.model.config import BridgeADConfig
from bridgead.model.detection import DetectionDecoder
from bridgead.model.ego import EGO_STATUS_SCALE, EgoAnchor, EgoQuery, EgoStatusHead
from bridgead.model.instance_bank import InstanceBank
from bridgead.model.losses import BridgeADLoss
from bridgead.model.mapping import MapDecoder
from bridgead.model.memory import MemoryQueue
from bridgead.model.motion_planning import AgentInteraction, Mot2DetFusion, MotionModule, PlanningModule
from bridgead.model.rescore import rescore

__all__ = ["EGO_STATUS_SCALE", "BridgeAD", "EgoQuery", "cruise_prior", "top_k_mask", "validate_inputs"]


def top_k_mask(scores: torch.Tensor, k: int) -> torch.Tensor | None:
    """(B, N) bool, True at the k highest scores of each row; None when k is 0 or >= N (all)."""
    if k <= 0 or k >= scores.shape[1]:
        return None
    top = scores.topk(k, dim=1).indices
    return torch.zeros_like(scores, dtype=torch.bool).scatter_(1, top, True)


def cruise_prior(speed: torch.Tensor, steps: int) -> torch.Tensor:
    """(B, steps, 2) waypoints of driving straight on at speed (B,) m/s, PLAN_DT apart
    (bridgead.data.cruise.cruise_extrapolation for one frame in numpy)."""
    t = PLAN_DT * torch.arange(1, steps + 1, device=speed.device, dtype=speed.dtype)
    x = speed[:, None] * t                                                               # (B, steps)
    return torch.stack([x, torch.zeros_like(x)], dim=-1)


class BridgeAD(nn.Module):
    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        self.config = config.validate()
        self.encoder = ImageEncoder(config)
        self.instance_bank = InstanceBank(config)
        self.detection = DetectionDecoder(config)
        self.mot2det = Mot2DetFusion(config) if config.mot2det else None
        self.mapping = MapDecoder(config)
        self.ego_query = EgoQuery(config)
        self.interaction = nn.ModuleList(AgentInteraction(config)
                                         for _ in range(config.num_interaction_layers))
        self.motion = MotionModule(config)
        self.planning = PlanningModule(config)
        cached = min(config.t_mot, config.t_m2m + config.memory_frames)
        self.memory = MemoryQueue(config.memory_frames, cached, config.t_plan)
        self.criterion = BridgeADLoss(config)
        # the official code's parts (None where the configuration does not use them)
        self.ego_status_head = EgoStatusHead(config) if config.ego_status_loss else None
        self.ego_anchor = EgoAnchor(config) if config.ego_anchor else None
        self.agent_queue = AgentQueue(config.agent_queue_length) if config.agent_temporal else None

    def _stream_states(self) -> list:
        """Every per-stream store of the model (what reset_memory clears)."""
        stores = [self.instance_bank, self.memory, self.agent_queue, self.ego_anchor, self.mapping.bank]
        return [s for s in stores if s is not None]

    # --- state -------------------------------------------------------------------
    def reset_memory(self, mask: torch.Tensor | None = None) -> None:
        """Clear the memory queue and instance bank of all streams, or those where mask (B,) is True."""
        if mask is not None:
            mask = torch.as_tensor(mask, dtype=torch.bool).reshape(-1)
        for store in self._stream_states():
            store.reset(mask)

    def detach_memory(self) -> None:
        """The memory queue and instance bank store detached tensors already; kept for trainers."""
        for store in (s.state for s in self._stream_states()):
            if store is not None:
                for key, value in store.items():
                    store[key] = value.detach()

    def loss(self, out: dict, targets: dict, stage: int | None = None) -> dict[str, torch.Tensor]:
        return self.criterion(out, targets, stage)

    # --- forward -------------------------------------------------------------------
    def forward(self, images: torch.Tensor, intrinsics: torch.Tensor, cam2ego: torch.Tensor,
                ego2world: torch.Tensor, timestamp: torch.Tensor, ego_status: torch.Tensor,
                command: torch.Tensor) -> dict:
        cfg = self.config
        validate_inputs(cfg, images, intrinsics, cam2ego, ego2world, timestamp, ego_status, command)
        b = images.shape[0]
        dev = images.device
        ego2world = ego2world.to(dev)
        timestamp = timestamp.to(dev)
        command = command.to(dev).long()
        feats = self.encoder(images.float())                                             # [(B, Cam, C, h, w)]
        img = {"features": feats, "intrinsics": intrinsics.to(dev).float(),
               "cam2ego": cam2ego.to(dev).float(),
               "image_wh": (cfg.image_width, cfg.image_height)}

        # detection and tracking
        self.memory.check_batch(b)
        bank = self.instance_bank.get(b, ego2world, timestamp)
        temp = None
        if bool(bank["temp_valid"].any()):
            temp = {"feature": bank["temp_feature"], "anchor": bank["temp_anchor"],
                    "valid": bank["temp_valid"]}
        feature, anchor, det_outputs = self.detection(bank["feature"], bank["anchor"], temp, img)
        track_ids = bank["track_ids"]
        history = self.memory.motion_history(track_ids, cfg.t_m2m, cfg.embed_dims, cfg.mot2det_mode_mean)
        if self.mot2det is not None:
            feature, anchor, cls = self.mot2det(feature, anchor, self.detection.anchor_encoder(anchor),
                                                history["m2d"], history["valid"])
            det_outputs.append({"anchor": anchor, "cls": cls})
        confidence = det_outputs[-1]["cls"].detach().sigmoid().max(dim=-1)               # (B, N)
        track_ids = self.instance_bank.assign_ids(confidence.values, track_ids)
        self.instance_bank.update(feature, anchor, confidence.values, track_ids, ego2world, timestamp,
                                  bank["temp_confidence"])

        # online mapping
        map_feature, map_embed, map_outputs = self.mapping(b, img, ego2world)

        # agent-agent and agent-map interaction with the ego query
        ego = self.ego_query(ego_status.to(dev).float(), feats[-1][:, 0])
        agent_pos = self.detection.anchor_encoder(anchor)                                # (B, N, C)
        agents = torch.cat([feature, ego[:, None]], dim=1)
        ego_box = None if self.ego_anchor is None else self.ego_anchor.get(b, dev)       # (B, 11)
        ego_pos = (self.ego_query.pos.expand(b, 1, -1) if ego_box is None
                   else self.detection.anchor_encoder(ego_box)[:, None])                  # (B, 1, C)
        pos = torch.cat([agent_pos, ego_pos], dim=1)
        agent_valid = top_k_mask(confidence.values, cfg.agent_topk)                       # (B, N) or None
        valid_with_ego = None if agent_valid is None else torch.cat(
            [agent_valid, torch.ones(b, 1, dtype=torch.bool, device=dev)], dim=1)
        extra = {}
        if cfg.map_topk:
            extra["map_valid"] = top_k_mask(map_outputs[-1]["cls"].detach().sigmoid().max(dim=-1).values,
                                            cfg.map_topk)
        if self.agent_queue is not None:
            extra["temporal"] = self._agent_temporal_keys(feature, anchor, track_ids, ego, ego_box, ego2world)
        for layer in self.interaction:
            agents = layer(agents, pos, map_feature, map_embed, valid_with_ego, **extra)
        objects, ego = agents[:, :-1], agents[:, -1]
        ego_status_pred = None
        if self.ego_status_head is not None:
            ego_status_pred = self.ego_status_head(ego, ego_pos[:, 0])                   # (B, D)

        # history-enhanced motion prediction and planning
        motion_anchor_inputs = (anchor, det_outputs[-1]["cls"]) if cfg.motion_anchors else ()
        motion_q, motion_offsets, motion_scores = self.motion(
            objects, history["m2m"] if cfg.his_mot else None, history["valid"], *motion_anchor_inputs)
        p2p, p2p_valid = self.memory.plan_history(b, cfg.t_p2p, cfg.embed_dims, cfg.num_plan_queries, dev)
        plan_q, plan_modes, plan_scores = self.planning(
            ego, p2p if cfg.his_plan else None, p2p_valid, motion_q, motion_scores, agent_pos,
            agent_valid if cfg.mot2plan_topk else None)
        self.memory.push(motion_q, motion_scores, track_ids, plan_q)
        if self.agent_queue is not None:
            # objects as they entered the interaction, the ego after it (official cache_planning)
            self.agent_queue.push(feature, anchor, track_ids, ego,
                                  torch.zeros_like(anchor[:, 0]) if ego_box is None else ego_box, ego2world)
        if self.ego_anchor is not None:
            self.ego_anchor.update(ego_status_pred[:, 0])
        if cfg.plan_cruise_prior:
            plan_modes = plan_modes + cruise_prior(ego_status.to(dev).float()[:, 0], cfg.t_plan)[:, None]
        # command-based selection among the planning modes
        group = command[:, None] * cfg.plan_modes + torch.arange(cfg.plan_modes, device=dev)   # (B, modes)
        boxes = geo.decode_boxes(anchor)                                                 # (B, N, 9)
        motion = motion_offsets + anchor[:, :, None, None, geo.X:geo.Y + 1]              # (B, N, M, T_mot, 2)
        select_scores = plan_scores
        if cfg.plan_rescore:
            select_scores = self._rescored(plan_scores, plan_modes, group, boxes, confidence.values, motion,
                                           motion_scores)
        best = select_scores.gather(1, group).argmax(dim=1)
        mode_index = group.gather(1, best[:, None]).squeeze(1)                           # (B,)
        plan = plan_modes[torch.arange(b, device=dev), mode_index]                       # (B, T_plan, 2)
        extra_out = {}
        if ego_status_pred is not None:
            extra_out["ego_status_pred"] = ego_status_pred       # (B, D) the predicted ego status
        if cfg.plan_rescore:
            extra_out["plan_scores_rescored"] = select_scores    # (B, Mp) what chose the mode
        return extra_out | {
            "det": det_outputs,                        # per layer: anchor (B, N, 11), cls (B, N, classes)
            "boxes": boxes,                            # (B, N, 9) x y z l w h yaw vx vy
            "box_scores": confidence.values,           # (B, N)
            "box_classes": confidence.indices,         # (B, N)
            "track_ids": track_ids,                    # (B, N), -1 = not (yet) tracked
            "map": map_outputs,                        # per layer: points (B, Nm, P, 2), cls (B, Nm, 3)
            "motion": motion,                          # (B, N, M, T_mot, 2) predicted positions
            "motion_offsets": motion_offsets,          # (B, N, M, T_mot, 2) from each agent's centre
            "motion_scores": motion_scores,            # (B, N, M) logits
            "plan_modes": plan_modes,                  # (B, Mp, T_plan, 2), mode = command * plan_modes + j
            "plan_scores": plan_scores,                # (B, Mp) logits
            "plan_mode_index": mode_index,             # (B,)
            "plan": plan,                              # (B, T_plan, 2) the chosen mode (ego frame, 0.5 s)
            "agent_valid": agent_valid,                # (B, N) bool, the agents the ego attends to; None: all
            "command": command,                        # (B,)
            "motion_queries": motion_q,                # (B, N, M, T_mot, C)
            "plan_queries": plan_q,                    # (B, Mp, T_plan, C)
        }

    def _agent_temporal_keys(self, feature: torch.Tensor, anchor: torch.Tensor, track_ids: torch.Tensor,
                             ego: torch.Tensor, ego_box: torch.Tensor | None, ego2world: torch.Tensor
                             ) -> dict[str, torch.Tensor]:
        """Each agent's own recent frames for the agent-temporal attention (agent_queue):
        features, positions (anchor encodings; the ego's learned position without ego_anchor)
        and validity, (B, N + 1, L, ...)."""
        ego_anchor = torch.zeros_like(anchor[:, 0]) if ego_box is None else ego_box
        keys = self.agent_queue.keys(feature, anchor, track_ids, ego, ego_anchor, ego2world)
        pos = self.detection.anchor_encoder(keys["anchor"])
        if ego_box is None:
            pos = torch.cat([pos[:, :-1], self.ego_query.pos.expand_as(pos[:, -1:])], dim=1)
        return {"feature": keys["feature"], "pos": pos, "valid": keys["valid"]}

    def _rescored(self, plan_scores: torch.Tensor, plan_modes: torch.Tensor, group: torch.Tensor,
                  boxes: torch.Tensor, confidence: torch.Tensor, motion: torch.Tensor,
                  motion_scores: torch.Tensor) -> torch.Tensor:
        """plan_scores (B, Mp) with the commanded group's collision-aware rescoring (rescore.py)."""
        cfg = self.config
        t = cfg.t_plan
        with torch.no_grad():
            plans = plan_modes.detach().gather(1, group[..., None, None].expand(-1, -1, t, 2))
            scores = rescore(plan_scores.detach().gather(1, group), plans, boxes.detach(),
                             confidence.detach(), motion.detach(), motion_scores.detach(),
                             (cfg.ego_length, cfg.ego_width), cfg.ego_box_offset)
            return plan_scores.detach().scatter(1, group, scores)

    def load_pretrained_backbone(self, source: str | dict[str, torch.Tensor]) -> None:
        """Load a torchvision-format ResNet state dict (a path or the dict) into the backbone."""
        state = source
        if isinstance(source, str):
            state = torch.load(source, map_location="cpu", weights_only=True)
        if isinstance(state, dict) and "state_dict" in state:
            state = state["state_dict"]
        load_torchvision_resnet(self.encoder.backbone, state)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


def validate_inputs(cfg: BridgeADConfig, images: torch.Tensor, intrinsics: torch.Tensor,
                    cam2ego: torch.Tensor,
                    ego2world: torch.Tensor, timestamp: torch.Tensor, ego_status: torch.Tensor,
                    command: torch.Tensor) -> None:
    """Raise ValueError naming the first problem with the model's inputs."""
    tensors = {"images": images, "intrinsics": intrinsics, "cam2ego": cam2ego, "ego2world": ego2world,
               "timestamp": timestamp, "ego_status": ego_status, "command": command}
    for name, t in tensors.items():
        if not isinstance(t, torch.Tensor):
            raise ValueError(f"{name} must be a torch.Tensor, got {type(t).__name__}")
    if images.dim() != 5:
        raise ValueError(f"images must be (B, {cfg.num_cams}, 3, H, W), got shape {tuple(images.shape)}")
    b = images.shape[0]
    if images.shape[1] != cfg.num_cams:
        raise ValueError(f"expected {cfg.num_cams} cameras, got {images.shape[1]} "
                         f"(images {tuple(images.shape)})")
    expected_img = (b, cfg.num_cams, 3, cfg.image_height, cfg.image_width)
    if tuple(images.shape) != expected_img:
        raise ValueError(f"images have shape {tuple(images.shape)}, "
                         f"config {cfg.name!r} expects {expected_img} "
                         "(resize them and scale K to match)")
    shapes = {"intrinsics": (b, cfg.num_cams, 3, 3), "cam2ego": (b, cfg.num_cams, 4, 4),
              "ego2world": (b, 4, 4),
              "timestamp": (b,), "ego_status": (b, cfg.ego_status_dim), "command": (b,)}
    for name, shape in shapes.items():
        if tuple(tensors[name].shape) != shape:
            raise ValueError(f"{name} has shape {tuple(tensors[name].shape)}, expected {shape}")
    # The images' range in one pass: a NaN makes its min NaN, an infinity its min or max
    # infinite, so the images need no isfinite pass of their own (the largest input).
    lo, hi = (float(v) for v in torch.aminmax(images))
    for name, t in tensors.items():
        if not t.is_floating_point():
            continue
        finite = math.isfinite(lo) and math.isfinite(hi) if t is images else bool(torch.isfinite(t).all())
        if not finite:
            raise ValueError(f"{name} contains NaN or infinite values")
    if lo < -1e-3 or hi > 1.0 + 1e-3:
        raise ValueError(f"images must be floats in [0, 1], got values in [{lo:.3g}, {hi:.3g}] "
                         "(divide 8-bit images by 255)")
    if bool(((command < 0) | (command >= cfg.num_commands)).any()):
        raise ValueError("command values must be 0 (right), 1 (left) or 2 (straight), "
                         f"got {command.tolist()}")
    if bool((intrinsics[..., 0, 0] <= 0).any() | (intrinsics[..., 1, 1] <= 0).any()):
        raise ValueError("intrinsics have a non-positive focal length")
    for name in ("cam2ego", "ego2world"):
        pose = tensors[name].double()
        det = torch.linalg.det(pose[..., :3, :3])
        if bool(((det - 1.0).abs() > 1e-3).any()):
            raise ValueError(f"{name} is not a rigid pose (rotation determinant "
                             f"{det.flatten().tolist()[:6]}; "
                             "a singular or non-invertible matrix)")
        bottom = pose[..., 3, :] - torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=pose.dtype, device=pose.device)
        if bool((bottom.abs() > 1e-6).any()):
            raise ValueError(f"{name} last row is not [0, 0, 0, 1]")
