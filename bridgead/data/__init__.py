"""Generated driving data: the shard format, its reader, batching and the streaming sampler."""

from bridgead.data.format import KeyFrame, ShardError, list_shards, read_scene, verify_shard, write_scene
from bridgead.data.stream import SceneDataset, StreamItem, StreamSampler

__all__ = ["KeyFrame", "SceneDataset", "ShardError", "StreamItem", "StreamSampler", "list_shards",
           "read_scene", "verify_shard", "write_scene"]
