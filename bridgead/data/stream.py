"""Streaming sampler: B parallel streams, each playing whole scenes frame by frame.

The model keeps a memory queue and instance bank per stream, so training must feed
consecutive key frames of one scene to the same batch slot and reset that slot's
memory when a new scene starts. Scenes are dealt to streams in a seeded shuffled order,
epoch after epoch; the sampler's whole state is a small dict, saved in checkpoints so
that a resumed run continues with exactly the frames it would have seen.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bridgead.data.format import KeyFrame, list_shards, read_scene


@dataclass
class StreamItem:
    """One batch slot's frame: scene index (into the dataset), frame index, scene start?"""

    scene: int
    frame: int
    starts_scene: bool


class StreamSampler:
    """Deals scenes of the given lengths to `batch_size` streams; `next()` gives one item per stream."""

    def __init__(self, scene_lengths: list[int], batch_size: int, seed: int):
        if not scene_lengths:
            raise ValueError("no scenes to sample from")
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.lengths = list(scene_lengths)
        self.batch_size = batch_size
        self.seed = seed
        self.epoch = 0
        self.order: list[int] = []
        self.cursor = 0
        self.streams: list[list[int] | None] = [None] * batch_size   # [scene, next frame] per stream
        self._new_epoch()

    def _new_epoch(self) -> None:
        rng = np.random.default_rng([self.seed, self.epoch])
        self.order = [int(i) for i in rng.permutation(len(self.lengths))]
        self.cursor = 0

    def _deal(self) -> int:
        if self.cursor >= len(self.order):
            self.epoch += 1
            self._new_epoch()
        scene = self.order[self.cursor]
        self.cursor += 1
        return scene

    def next(self) -> list[StreamItem]:
        items = []
        for b in range(self.batch_size):
            slot = self.streams[b]
            start = slot is None or slot[1] >= self.lengths[slot[0]]
            if start:
                slot = [self._deal(), 0]
                self.streams[b] = slot
            items.append(StreamItem(scene=slot[0], frame=slot[1], starts_scene=start))
            slot[1] += 1
        return items

    def state_dict(self) -> dict:
        return {"epoch": self.epoch, "cursor": self.cursor, "seed": self.seed,
                "streams": [None if s is None else list(s) for s in self.streams]}

    def load_state_dict(self, state: dict) -> None:
        if state["seed"] != self.seed:
            raise ValueError(f"sampler state was saved with seed {state['seed']}, this run uses {self.seed}")
        self.epoch = int(state["epoch"])
        self._new_epoch()
        self.cursor = int(state["cursor"])
        self.streams = [None if s is None else list(s) for s in state["streams"]]


class SceneDataset:
    """The intact scenes under one or more data directories (corrupt shards skipped with
    a warning), in the order given.

    Keeps the most recently used scenes in memory (images stay JPEG until used), enough
    for every stream to hold its current scene.
    """

    def __init__(self, roots: Path | str | Sequence[Path | str], cache_scenes: int = 8):
        self.roots = [Path(roots)] if isinstance(roots, (str, Path)) else [Path(r) for r in roots]
        if not self.roots:
            raise ValueError("no data directory given")
        if len(set(self.roots)) != len(self.roots):
            raise ValueError(f"a data directory is given twice: {[str(r) for r in self.roots]}")
        shards = []
        for root in self.roots:
            found = list_shards(root)
            if not found:
                raise FileNotFoundError(f"no intact scene shards (scene_*.npz with sidecar) under {root}")
            shards += found
        self.paths = [p for p, _ in shards]
        self.meta = [m for _, m in shards]
        self.lengths = [int(m["frames"]) for m in self.meta]
        self.cache_scenes = max(1, cache_scenes)
        self._cache: dict[int, list[KeyFrame]] = {}

    def __len__(self) -> int:
        return len(self.paths)

    @property
    def num_frames(self) -> int:
        return sum(self.lengths)

    def scene(self, index: int) -> list[KeyFrame]:
        if index not in self._cache:
            while len(self._cache) >= self.cache_scenes:
                self._cache.pop(next(iter(self._cache)))
            # Verified when listed; the file is read again here, so check again for a shard
            # overwritten in between (a concurrent datagen).
            self._cache[index] = read_scene(self.paths[index], verify=True)
        return self._cache[index]

    def frame(self, item: StreamItem) -> KeyFrame:
        return self.scene(item.scene)[item.frame]
