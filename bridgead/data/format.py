"""On-disk format of generated driving data: one shard file per scene.

A scene of key frames (2 Hz) is stored as `scene_NNNNNN.npz` plus a sidecar
`scene_NNNNNN.json` holding the shard's SHA-256, frame count and scene description.
The npz is written under a temporary name and renamed into place, and the sidecar is
written (the same way) only after it: a shard without a sidecar, or whose bytes do not
hash to the sidecar's digest, is half-written or corrupt and is skipped with a warning.

Nothing is pickled (np.load(..., allow_pickle=False)): ragged per-frame data (boxes,
map polylines, JPEG bytes) is flattened and indexed by offset arrays.

All geometry of a frame is in the ego frame of that frame (x forward, y left, z up,
origin at the rear-axle centre), SI units. Images are JPEG-encoded (cv2.imencode), BGR
order on disk, RGB in memory.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bridgead.interface import CAMERA_NAMES, T_MOT, T_PLAN

FORMAT_VERSION = 1
SHARD_PREFIX = "scene_"
BOX_DIM = 9          # x, y, z, l, w, h, yaw, vx, vy
CANBUS_DIM = 16


class ShardError(ValueError):
    """A shard that cannot be used: missing sidecar, checksum mismatch, unreadable."""


@dataclass
class KeyFrame:
    """One 2 Hz key frame of a scene (everything in the ego frame of this frame).

    images: {camera: (H, W, 3) uint8 RGB} when decoded; jpeg: {camera: bytes} as stored.
    intrinsics: (6, 3, 3), cam2ego: (6, 4, 4) in CAMERA_NAMES order. ego2world: (4, 4).
    speed (m/s), yaw_rate (rad/s), velocity (2,), acceleration (2,): ego frame;
    canbus: (16,) nuScenes layout. command: NeuroNCAP index (0 right, 1 left, 2 straight).
    gt_boxes: (N, 9) x, y, z, l, w, h, yaw, vx, vy; gt_classes, gt_ids: (N,) int64;
    gt_future: (N, T_MOT, 2) future centres in this frame; gt_future_valid: (N, T_MOT).
    ego_future: (T_PLAN, 2) future rear-axle positions; ego_future_valid: (T_PLAN,).
    ego_size: (l, w) of the ego box; ego_box_offset: forward offset of the box centre
    from the rear axle, m (for collision checks of planned trajectories).
    map_polylines: list of (P, 2); map_classes: (L,) int64 (MAP_CLASSES index).
    """

    timestamp: float
    intrinsics: np.ndarray
    cam2ego: np.ndarray
    ego2world: np.ndarray
    speed: float
    yaw_rate: float
    velocity: np.ndarray
    acceleration: np.ndarray
    canbus: np.ndarray
    command: int
    gt_boxes: np.ndarray
    gt_classes: np.ndarray
    gt_ids: np.ndarray
    gt_future: np.ndarray
    gt_future_valid: np.ndarray
    ego_future: np.ndarray
    ego_future_valid: np.ndarray
    map_polylines: list[np.ndarray] = field(default_factory=list)
    map_classes: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    ego_size: tuple[float, float] = (4.5, 1.9)
    ego_box_offset: float = 1.3
    jpeg: dict[str, bytes] = field(default_factory=dict)
    images: dict[str, np.ndarray] | None = None

    def decoded_images(self) -> dict[str, np.ndarray]:
        """{camera: (H, W, 3) uint8 RGB}, decoding the JPEGs on first use."""
        if self.images is None:
            self.images = {cam: decode_jpeg(self.jpeg[cam]) for cam in CAMERA_NAMES}
        return self.images


def encode_jpeg(rgb: np.ndarray, quality: int = 90) -> bytes:
    """(H, W, 3) uint8 RGB -> JPEG bytes."""
    import cv2

    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ShardError("cv2.imencode failed")
    return buf.tobytes()


def decode_jpeg(data: bytes) -> np.ndarray:
    """JPEG bytes -> (H, W, 3) uint8 RGB."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ShardError("undecodable JPEG in shard")
    return np.ascontiguousarray(img[..., ::-1])


def shard_paths(root: Path, index: int) -> tuple[Path, Path]:
    """(npz path, sidecar path) of scene `index` under root."""
    stem = f"{SHARD_PREFIX}{index:06d}"
    return root / f"{stem}.npz", root / f"{stem}.json"


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def atomic_write_bytes(path: Path, writer) -> None:
    """Write through `writer(file_handle)` into a temp file, fsync, rename onto path."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as fh:
        writer(fh)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def _ragged(arrays: list[np.ndarray], tail: tuple[int, ...], dtype) -> tuple[np.ndarray, np.ndarray]:
    """Concatenate arrays of shape (n_i, *tail) -> (sum n_i, *tail) and offsets (len+1,)."""
    offsets = np.zeros(len(arrays) + 1, np.int64)
    for i, a in enumerate(arrays):
        offsets[i + 1] = offsets[i] + len(a)
    if offsets[-1] == 0:
        return np.zeros((0, *tail), dtype), offsets
    return np.concatenate([np.asarray(a, dtype).reshape(-1, *tail) for a in arrays]), offsets


def write_scene(root: Path, index: int, frames: list[KeyFrame], scene_info: dict) -> Path:
    """Write one scene shard atomically; return the npz path.

    scene_info: JSON-serialisable description (world, route, seed, actors, ...) kept in
    the sidecar for provenance and scene-level statistics.
    """
    if not frames:
        raise ShardError(f"scene {index}: no frames to write")
    root.mkdir(parents=True, exist_ok=True)
    npz_path, meta_path = shard_paths(root, index)
    arrays: dict[str, np.ndarray] = {}
    arrays["timestamp"] = np.array([f.timestamp for f in frames], np.float64)
    arrays["intrinsics"] = np.stack([f.intrinsics for f in frames]).astype(np.float32)
    arrays["cam2ego"] = np.stack([f.cam2ego for f in frames]).astype(np.float32)
    arrays["ego2world"] = np.stack([f.ego2world for f in frames]).astype(np.float64)
    arrays["speed"] = np.array([f.speed for f in frames], np.float32)
    arrays["yaw_rate"] = np.array([f.yaw_rate for f in frames], np.float32)
    arrays["velocity"] = np.stack([f.velocity for f in frames]).astype(np.float32)
    arrays["acceleration"] = np.stack([f.acceleration for f in frames]).astype(np.float32)
    arrays["canbus"] = np.stack([f.canbus for f in frames]).astype(np.float32)
    arrays["command"] = np.array([f.command for f in frames], np.int64)
    arrays["ego_future"] = np.stack([f.ego_future for f in frames]).astype(np.float32)
    arrays["ego_future_valid"] = np.stack([f.ego_future_valid for f in frames]).astype(bool)
    arrays["ego_size"] = np.array([f.ego_size for f in frames], np.float32)
    arrays["ego_box_offset"] = np.array([f.ego_box_offset for f in frames], np.float32)
    arrays["gt_boxes"], arrays["box_offsets"] = _ragged([f.gt_boxes for f in frames], (BOX_DIM,), np.float32)
    arrays["gt_classes"], _ = _ragged([f.gt_classes for f in frames], (), np.int64)
    arrays["gt_ids"], _ = _ragged([f.gt_ids for f in frames], (), np.int64)
    arrays["gt_future"], _ = _ragged([f.gt_future for f in frames], (T_MOT, 2), np.float32)
    arrays["gt_future_valid"], _ = _ragged([f.gt_future_valid for f in frames], (T_MOT,), bool)
    # Map: polylines per frame, points per polyline.
    lines = [p for f in frames for p in f.map_polylines]
    arrays["map_points"], arrays["map_point_offsets"] = _ragged(lines, (2,), np.float32)
    arrays["map_classes"], arrays["map_line_offsets"] = _ragged([f.map_classes for f in frames], (), np.int64)
    # Images: JPEG bytes of (frame, camera) in CAMERA_NAMES order.
    blobs = [np.frombuffer(f.jpeg[cam], np.uint8) for f in frames for cam in CAMERA_NAMES]
    arrays["jpeg"], arrays["jpeg_offsets"] = _ragged(blobs, (), np.uint8)
    arrays["format_version"] = np.array(FORMAT_VERSION)

    atomic_write_bytes(npz_path, lambda fh: np.savez(fh, **arrays))
    meta = {"format_version": FORMAT_VERSION, "index": index, "frames": len(frames),
            "bytes": npz_path.stat().st_size, "sha256": file_sha256(npz_path), "scene": scene_info}
    atomic_write_bytes(meta_path, lambda fh: fh.write(json.dumps(meta, indent=1).encode()))
    return npz_path


def verify_shard(npz_path: Path) -> dict:
    """The sidecar of a complete, intact shard; ShardError naming the problem otherwise."""
    meta_path = npz_path.with_suffix(".json")
    if not npz_path.exists():
        raise ShardError(f"{npz_path}: shard file missing")
    if not meta_path.exists():
        raise ShardError(f"{npz_path}: no sidecar {meta_path.name} (half-written shard)")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ShardError(f"{meta_path}: unreadable sidecar ({exc})") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise ShardError(f"{npz_path}: format version {meta.get('format_version')!r}, "
                         f"expected {FORMAT_VERSION}")
    if npz_path.stat().st_size != meta.get("bytes"):
        raise ShardError(f"{npz_path}: size {npz_path.stat().st_size} != sidecar's "
                         f"{meta.get('bytes')} (truncated)")
    if file_sha256(npz_path) != meta.get("sha256"):
        raise ShardError(f"{npz_path}: SHA-256 mismatch (corrupt shard)")
    return meta


def read_scene(npz_path: Path, verify: bool = True) -> list[KeyFrame]:
    """All key frames of one shard, images left JPEG-encoded (decode on use)."""
    if verify:
        verify_shard(npz_path)
    try:
        with np.load(npz_path, allow_pickle=False) as z:
            a = {k: z[k] for k in z.files}
    except Exception as exc:  # zip/npy errors of a damaged file
        raise ShardError(f"{npz_path}: unreadable ({type(exc).__name__}: {exc})") from None
    n = len(a["timestamp"])
    bo, po, lo, jo = a["box_offsets"], a["map_point_offsets"], a["map_line_offsets"], a["jpeg_offsets"]
    frames = []
    for i in range(n):
        b0, b1 = bo[i], bo[i + 1]
        l0, l1 = lo[i], lo[i + 1]
        lines = [a["map_points"][po[j]:po[j + 1]] for j in range(l0, l1)]
        jpeg = {cam: a["jpeg"][jo[i * 6 + c]:jo[i * 6 + c + 1]].tobytes()
                for c, cam in enumerate(CAMERA_NAMES)}
        frames.append(KeyFrame(
            timestamp=float(a["timestamp"][i]), intrinsics=a["intrinsics"][i], cam2ego=a["cam2ego"][i],
            ego2world=a["ego2world"][i], speed=float(a["speed"][i]), yaw_rate=float(a["yaw_rate"][i]),
            velocity=a["velocity"][i], acceleration=a["acceleration"][i], canbus=a["canbus"][i],
            command=int(a["command"][i]), gt_boxes=a["gt_boxes"][b0:b1], gt_classes=a["gt_classes"][b0:b1],
            gt_ids=a["gt_ids"][b0:b1], gt_future=a["gt_future"][b0:b1],
            gt_future_valid=a["gt_future_valid"][b0:b1], ego_future=a["ego_future"][i],
            ego_future_valid=a["ego_future_valid"][i], map_polylines=lines,
            map_classes=a["map_classes"][l0:l1], ego_size=tuple(float(v) for v in a["ego_size"][i]),
            ego_box_offset=float(a["ego_box_offset"][i]), jpeg=jpeg))
    return frames


def list_shards(root: Path, warn: bool = True) -> list[tuple[Path, dict]]:
    """(npz path, sidecar) of every intact shard under root, sorted by index.

    Corrupt or half-written shards are skipped with a warning naming the file.
    """
    root = Path(root)
    if not root.is_dir():
        raise ShardError(f"data directory {root} does not exist")
    good = []
    for npz_path in sorted(root.glob(f"{SHARD_PREFIX}*.npz")):
        try:
            good.append((npz_path, verify_shard(npz_path)))
        except ShardError as exc:
            if warn:
                warnings.warn(f"skipping shard: {exc}", stacklevel=2)
    return good


def check_shapes(frame: KeyFrame) -> None:
    """Raise ShardError when a frame's arrays do not have the documented shapes."""
    n = len(frame.gt_boxes)
    expect = {
        "intrinsics": (frame.intrinsics, (6, 3, 3)), "cam2ego": (frame.cam2ego, (6, 4, 4)),
        "ego2world": (frame.ego2world, (4, 4)), "canbus": (frame.canbus, (CANBUS_DIM,)),
        "gt_boxes": (frame.gt_boxes, (n, BOX_DIM)), "gt_future": (frame.gt_future, (n, T_MOT, 2)),
        "gt_future_valid": (frame.gt_future_valid, (n, T_MOT)), "ego_future": (frame.ego_future, (T_PLAN, 2)),
        "ego_future_valid": (frame.ego_future_valid, (T_PLAN,)),
    }
    for name, (arr, shape) in expect.items():
        if np.shape(arr) != shape:
            raise ShardError(f"frame field {name} has shape {np.shape(arr)}, expected {shape}")
