"""Instance bank: learned anchors, and the instances propagated between frames (tracking).

Per stream (batch element) it keeps the Nt most confident instances of the last frame
with their features, anchors, confidences and track ids. At the next frame their anchors
are moved by their velocity over dt and by the ego motion (from ego2world), and they fill
the first Nt query slots; the remaining slots come from the learned anchors. Instances
that persist keep their id; a new instance gets an id once its confidence reaches
track_threshold (the ID assignment of Sparse4Dv3).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from bridgead.model import geometry as geo
from bridgead.model.config import BridgeADConfig
from bridgead.model.streams import StreamState


def initial_anchors(config: BridgeADConfig) -> torch.Tensor:
    """(N, 11) anchors spread on a grid over the detection range, car-sized, varied yaw."""
    n = config.num_queries
    x0, y0, x1, y1 = config.det_range
    cols = max(1, round(math.sqrt(n * (x1 - x0) / (y1 - y0))))
    rows = math.ceil(n / cols)
    xs = torch.linspace(x0, x1, cols + 2)[1:-1]
    ys = torch.linspace(y0, y1, rows + 2)[1:-1]
    grid = torch.stack(torch.meshgrid(xs, ys, indexing="ij"), dim=-1).reshape(-1, 2)[:n]
    yaw = torch.arange(n) % 4 * (math.pi / 4)
    anchor = torch.zeros(n, geo.ANCHOR_DIMS)
    anchor[:, geo.X:geo.Y + 1] = grid
    anchor[:, geo.Z] = 0.8
    anchor[:, geo.LOG_L:geo.LOG_H + 1] = torch.tensor([4.5, 1.9, 1.6]).log()
    anchor[:, geo.SIN_YAW] = yaw.sin()
    anchor[:, geo.COS_YAW] = yaw.cos()
    return anchor


class InstanceBank(StreamState, nn.Module):
    def __init__(self, config: BridgeADConfig) -> None:
        super().__init__()
        self.num_queries = config.num_queries
        self.num_temp = config.num_temp_instances
        self.decay = config.confidence_decay
        self.threshold = config.track_threshold
        self.anchor = nn.Parameter(initial_anchors(config))                          # (N, 11)
        self.instance_feature = nn.Parameter(torch.zeros(config.num_queries, config.embed_dims))
        self.state: dict[str, torch.Tensor] | None = None

    # --- per-stream state (reset: StreamState) --------------------------------------
    def _ensure_state(self, batch: int, device: torch.device) -> dict[str, torch.Tensor]:
        if self.state is not None and self.state["valid"].shape[0] != batch:
            if bool(self.state["valid"].any()):
                raise ValueError(f"batch size changed from {self.state['valid'].shape[0]} to {batch} "
                                 "while streams are in memory; call reset_memory() first")
            self.state = None
        if self.state is None:
            c = self.instance_feature.shape[1]
            self.state = {
                "feature": torch.zeros(batch, self.num_temp, c, device=device),
                "anchor": torch.zeros(batch, self.num_temp, geo.ANCHOR_DIMS, device=device),
                "confidence": torch.zeros(batch, self.num_temp, device=device),
                "ids": torch.full((batch, self.num_temp), -1, dtype=torch.long, device=device),
                "valid": torch.zeros(batch, dtype=torch.bool, device=device),
                "ego2world": torch.eye(4, device=device).repeat(batch, 1, 1),
                "timestamp": torch.zeros(batch, dtype=torch.float64, device=device),
                "next_id": torch.zeros(batch, dtype=torch.long, device=device),
            }
        return self.state

    # --- per frame -----------------------------------------------------------------
    def get(self, batch: int, ego2world: torch.Tensor, timestamp: torch.Tensor) -> dict[str, torch.Tensor]:
        """Queries for this frame.

        Returns feature (B, N, C), anchor (B, N, 11), track_ids (B, N) (-1 = none), and the
        temporal keys: temp_feature (B, Nt, C), temp_anchor (B, Nt, 11), temp_valid (B,).
        """
        st = self._ensure_state(batch, ego2world.device)
        valid = st["valid"]
        dt = (timestamp.to(torch.float64) - st["timestamp"])
        bad = valid & (dt <= 0)
        if bool(bad.any()):
            idx = int(bad.nonzero()[0])
            raise ValueError(f"timestamp of stream {idx} did not increase since its previous frame "
                             f"({float(st['timestamp'][idx])} -> {float(timestamp[idx])}); "
                             "call reset_memory() between runs")
        prev_to_cur = geo.relative_pose(st["ego2world"], ego2world.to(st["ego2world"].dtype))
        temp_anchor = geo.transform_anchors(st["anchor"], prev_to_cur.float(), dt.float() * valid)
        feature = self.instance_feature.unsqueeze(0).expand(batch, -1, -1)
        anchor = self.anchor.unsqueeze(0).expand(batch, -1, -1)
        v = valid[:, None, None]
        nt = self.num_temp
        feature = torch.cat([torch.where(v, st["feature"], feature[:, :nt]), feature[:, nt:]], dim=1)
        anchor = torch.cat([torch.where(v, temp_anchor, anchor[:, :nt]), anchor[:, nt:]], dim=1)
        ids = torch.full((batch, self.num_queries), -1, dtype=torch.long, device=ego2world.device)
        ids[:, :nt] = torch.where(valid[:, None], st["ids"], ids[:, :nt])
        return {"feature": feature, "anchor": anchor, "track_ids": ids,
                "temp_feature": st["feature"], "temp_anchor": temp_anchor, "temp_valid": valid,
                "temp_confidence": torch.where(valid[:, None], st["confidence"], 0.0)}

    def assign_ids(self, confidence: torch.Tensor, track_ids: torch.Tensor) -> torch.Tensor:
        """New ids for instances without one whose confidence reached the threshold. (B, N) -> (B, N)."""
        st = self.state
        assert st is not None, "get() must run before assign_ids()"
        ids = track_ids.clone()
        new = (ids < 0) & (confidence >= self.threshold)                                 # (B, N)
        order = new.long().cumsum(dim=1) - 1                                             # rank among new
        ids = torch.where(new, st["next_id"][:, None] + order, ids)
        st["next_id"] = st["next_id"] + new.long().sum(dim=1)
        return ids

    def update(self, feature: torch.Tensor, anchor: torch.Tensor, confidence: torch.Tensor,
               track_ids: torch.Tensor, ego2world: torch.Tensor, timestamp: torch.Tensor,
               prev_confidence: torch.Tensor) -> None:
        """Cache the Nt most confident instances of this frame (detached)."""
        st = self.state
        assert st is not None
        nt = self.num_temp
        conf = confidence.detach().clone()
        # Sparse4Dv3: a propagated instance keeps max(decayed previous, current) confidence
        conf[:, :nt] = torch.maximum(conf[:, :nt], prev_confidence * self.decay)
        top = conf.topk(nt, dim=1).indices                                               # (B, Nt)
        st["feature"] = feature.detach().gather(1, top[..., None].expand(-1, -1, feature.shape[-1]))
        st["anchor"] = anchor.detach().gather(1, top[..., None].expand(-1, -1, anchor.shape[-1]))
        st["confidence"] = conf.gather(1, top)
        st["ids"] = track_ids.gather(1, top)
        st["valid"] = torch.ones_like(st["valid"])
        st["ego2world"] = ego2world.detach().to(st["ego2world"].dtype).clone()
        st["timestamp"] = timestamp.detach().to(torch.float64).clone()
