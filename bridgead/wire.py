"""NeuroNCAP's model-node wire format: Observation <-> request JSON, Plan <-> response JSON.

The field names and encodings follow NeuroNCAP's model client (atonderski/neuro-ncap,
`neuro_ncap/components/model_api.py`; DESIGN.md "HTTP model node"), so a NeuroNCAP
model node can drive the testbed and `bridgead serve` can answer NeuroNCAP:

request  {images: {cam: base64(torch.save(uint8 tensor (H, W, 3)))}, ego2world: 4x4,
          timestamp: int microseconds, canbus: 16 floats, command: int (RIGHT 0, LEFT 1,
          STRAIGHT 2), calibration: {camera2image: {cam: 3x3}, camera2ego: {cam: 4x4},
          lidar2ego: 4x4}}
response {trajectory: N x 2 (ego frame, 0.5 s apart), aux_outputs: {objects_in_bev: N x 5
          (x, y, l, w, yaw), object_classes, object_scores, object_ids, future_trajs:
          N x modes x steps x 2}}

Extensions, ignored by NeuroNCAP (its client reads only the keys above, its nodes'
pydantic models drop unknown keys): the request may carry `route` (P x 2 world
polyline) so that route-following planners work through a node; the response's
aux_outputs may carry `bridgead_*` keys with what the NeuroNCAP fields cannot hold
(3D boxes, motion mode scores, all planning modes with scores, map), so that the safety
layer sees the same aux through a node as in process.

Images are decoded with `torch.load(..., weights_only=True)`: a node never unpickles
arbitrary objects from the network.
"""

from __future__ import annotations

import base64
import binascii
import io
from typing import Any

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from bridgead.interface import (
    CAMERA_NAMES,
    Command,
    EgoState,
    Observation,
    Plan,
    PlanAux,
)

# nuScenes has a lidar; the testbed has none. Its pose is sent as the ego origin.
LIDAR2EGO = np.eye(4)
# Boxes on the wire carry no height; a planner that sends only NeuroNCAP's fields gets
# boxes of this height standing on the ground.
DEFAULT_BOX_HEIGHT_M = 1.6


class WireError(ValueError):
    """A request or response that does not follow the wire format; the message names the field."""


# ----------------------------------------------------------------------------- images

def encode_image(image: np.ndarray) -> str:
    """(H, W, 3) uint8 -> base64 text of a torch.save'd tensor."""
    image = np.ascontiguousarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise WireError(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    buffer = io.BytesIO()
    torch.save(torch.from_numpy(image), buffer)
    return base64.b64encode(buffer.getvalue()).decode("utf-8")


def decode_image(text: str, camera: str) -> np.ndarray:
    """base64 of a torch.save'd uint8 (H, W, 3) tensor -> numpy array; WireError naming the camera."""
    try:
        raw = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise WireError(f"images.{camera}: not valid base64 ({exc})") from None
    try:
        tensor = torch.load(io.BytesIO(raw), weights_only=True, map_location="cpu")
    except Exception as exc:  # torch raises many types for bad or unsafe payloads
        raise WireError(f"images.{camera}: not a torch.save'd tensor loadable with weights_only=True "
                        f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    if not isinstance(tensor, torch.Tensor):
        raise WireError(f"images.{camera}: payload is a {type(tensor).__name__}, expected a tensor")
    if tensor.dtype != torch.uint8 or tensor.ndim != 3 or tensor.shape[2] != 3:
        raise WireError(f"images.{camera}: tensor is {tuple(tensor.shape)} {tensor.dtype}, "
                        f"expected (H, W, 3) uint8")
    return tensor.numpy().copy()


# ----------------------------------------------------------------------------- request

class _Calibration(BaseModel):
    model_config = ConfigDict(extra="ignore")
    camera2image: dict[str, list[list[float]]]
    camera2ego: dict[str, list[list[float]]]
    lidar2ego: list[list[float]] | None = None


class _InferRequest(BaseModel):
    model_config = ConfigDict(extra="ignore")
    images: dict[str, str]
    ego2world: list[list[float]]
    timestamp: int
    canbus: list[float] = Field(min_length=16, max_length=16)
    command: int
    calibration: _Calibration
    route: list[list[float]] | None = None  # extension

    @field_validator("command")
    @classmethod
    def _command_index(cls, value: int) -> int:
        if value not in (0, 1, 2):
            raise ValueError("must be 0 (right), 1 (left) or 2 (straight)")
        return value


def _matrix(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise WireError(f"{name}: shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise WireError(f"{name}: contains NaN or infinite values")
    return array


def _validation_message(exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        where = ".".join(str(p) for p in err["loc"]) or "body"
        parts.append(f"{where}: {err['msg']}")
    return "; ".join(parts)


def observation_to_request(observation: Observation, send_route: bool = True) -> dict[str, Any]:
    """The JSON body of POST /infer for one observation."""
    cameras = [c for c in CAMERA_NAMES if c in observation.images] + \
              [c for c in observation.images if c not in CAMERA_NAMES]
    body: dict[str, Any] = {
        "images": {cam: encode_image(observation.images[cam]) for cam in cameras},
        "ego2world": np.asarray(observation.ego2world, dtype=float).tolist(),
        # NeuroNCAP sends integer microseconds.
        "timestamp": int(round(observation.timestamp * 1e6)),
        "canbus": np.asarray(observation.ego_state.canbus, dtype=float).reshape(16).tolist(),
        "command": Command(observation.command).neuroncap_index,
        "calibration": {
            "camera2image": {cam: np.asarray(observation.calibration[cam][0], dtype=float).tolist()
                             for cam in cameras},
            "camera2ego": {cam: np.asarray(observation.calibration[cam][1], dtype=float).tolist()
                           for cam in cameras},
            "lidar2ego": LIDAR2EGO.tolist(),
        },
    }
    if send_route:
        body["route"] = np.asarray(observation.route, dtype=float).reshape(-1, 2).tolist()
    return body


def request_to_observation(body: Any) -> Observation:
    """Parse and validate a POST /infer body; WireError naming the first bad field."""
    if not isinstance(body, dict):
        raise WireError(f"body must be a JSON object, got {type(body).__name__}")
    try:
        req = _InferRequest.model_validate(body)
    except ValidationError as exc:
        raise WireError(_validation_message(exc)) from None
    if not req.images:
        raise WireError("images: no camera given")
    images = {cam: decode_image(text, cam) for cam, text in req.images.items()}
    calibration = {}
    for cam in images:
        if cam not in req.calibration.camera2image or cam not in req.calibration.camera2ego:
            raise WireError(f"calibration: camera {cam} has an image but no camera2image/camera2ego")
        k = _matrix(req.calibration.camera2image[cam], (3, 3), f"calibration.camera2image.{cam}")
        cam2ego = _matrix(req.calibration.camera2ego[cam], (4, 4), f"calibration.camera2ego.{cam}")
        calibration[cam] = (k, cam2ego)
    canbus = _matrix(req.canbus, (16,), "canbus")
    # nuScenes CAN-bus layout: acceleration 7-9, rotation rate 10-12, velocity 13-15 (ego frame).
    velocity = canbus[13:15].copy()
    ego_state = EgoState(speed=float(np.linalg.norm(velocity)), velocity=velocity,
                         acceleration=canbus[7:9].copy(), yaw_rate=float(canbus[12]), canbus=canbus)
    # NeuroNCAP sends no route (its models follow the command); ours may.
    route = _matrix(req.route, (len(req.route), 2), "route") if req.route else np.zeros((0, 2))
    return Observation(
        timestamp=req.timestamp * 1e-6,
        images=images,
        calibration=calibration,
        ego2world=_matrix(req.ego2world, (4, 4), "ego2world"),
        ego_state=ego_state,
        route=route,
        command=Command.from_neuroncap_index(req.command),
    )


# ----------------------------------------------------------------------------- response

def _list(array: np.ndarray | None) -> list | None:
    return None if array is None else np.asarray(array).tolist()


def plan_to_response(plan: Plan) -> dict[str, Any]:
    """The JSON body answering POST /infer."""
    aux_out: dict[str, Any] = {}
    aux = plan.aux
    boxes = None if aux is None or aux.boxes is None else np.asarray(aux.boxes, dtype=float).reshape(-1, 7)
    # No objects: the object fields are left out, not sent as []. NeuroNCAP's client reads
    # a missing field as empty, but parses [] as a 1-D tensor and refuses it for the N x 5
    # and N x modes x steps x 2 fields (it checks the number of dimensions).
    if boxes is not None and len(boxes):
        n = len(boxes)
        aux_out["objects_in_bev"] = boxes[:, [0, 1, 3, 4, 6]].tolist()
        aux_out["object_classes"] = list(aux.box_classes) if aux.box_classes is not None else ["car"] * n
        aux_out["object_scores"] = _list(aux.box_scores) if aux.box_scores is not None else [1.0] * n
        aux_out["object_ids"] = (np.asarray(aux.track_ids).astype(int).tolist()
                                 if aux.track_ids is not None else list(range(n)))
        if aux.motion is not None:
            aux_out["future_trajs"] = _list(aux.motion)
        aux_out["bridgead_boxes"] = boxes.tolist()
    if aux is not None:
        for key in ("motion_scores", "plan_modes", "plan_scores", "map_scores", "plan_mode_commands"):
            value = getattr(aux, key)
            if value is not None and np.asarray(value).size:
                aux_out[f"bridgead_{key}"] = _list(value)
        if aux.chosen_mode is not None:
            aux_out["bridgead_chosen_mode"] = int(aux.chosen_mode)
        if aux.map_polylines is not None:
            aux_out["bridgead_map_polylines"] = [np.asarray(p).tolist() for p in aux.map_polylines]
            aux_out["bridgead_map_classes"] = list(aux.map_classes or [])
    return {"trajectory": np.asarray(plan.trajectory, dtype=float).tolist(), "aux_outputs": aux_out}


def _optional_array(aux: dict, key: str, ndim: int, n: int | None = None) -> np.ndarray | None:
    value = aux.get(key)
    if value is None:
        return None
    array = np.asarray(value, dtype=float)
    if array.size == 0:
        return None
    if array.ndim != ndim or (n is not None and array.shape[0] != n):
        raise WireError(f"aux_outputs.{key}: shape {array.shape} does not fit {ndim} dims"
                        + (f" with {n} objects" if n is not None else ""))
    return array


def response_to_plan(body: Any) -> Plan:
    """Parse a node's /infer answer into a Plan (validated: trajectory shape, finite values)."""
    if not isinstance(body, dict) or "trajectory" not in body:
        raise WireError("response has no 'trajectory'")
    try:
        trajectory = np.asarray(body["trajectory"], dtype=float)
    except (TypeError, ValueError):
        raise WireError("response trajectory is not a numeric N x 2 list") from None
    aux_in = body.get("aux_outputs") or {}
    if not isinstance(aux_in, dict):
        raise WireError("response aux_outputs is not an object")
    plan = Plan(trajectory=trajectory, aux=_aux_from_wire(aux_in) if aux_in else None)
    try:
        plan.validate()
    except ValueError as exc:
        raise WireError(f"node answered an invalid plan: {exc}") from None
    return plan


def _aux_from_wire(aux: dict) -> PlanAux:
    bev = _optional_array(aux, "objects_in_bev", 2)
    boxes = _optional_array(aux, "bridgead_boxes", 2)
    if boxes is None and bev is not None:
        if bev.shape[1] != 5:
            raise WireError(f"aux_outputs.objects_in_bev: shape {bev.shape}, expected N x 5")
        n = len(bev)
        boxes = np.stack([bev[:, 0], bev[:, 1], np.full(n, DEFAULT_BOX_HEIGHT_M / 2), bev[:, 2], bev[:, 3],
                          np.full(n, DEFAULT_BOX_HEIGHT_M), bev[:, 4]], axis=1)
    n = None if boxes is None else len(boxes)
    if boxes is not None and boxes.shape[1] != 7:
        raise WireError(f"aux_outputs.bridgead_boxes: shape {boxes.shape}, expected N x 7")
    scores = _optional_array(aux, "object_scores", 1, n)
    ids = _optional_array(aux, "object_ids", 1, n)
    classes = aux.get("object_classes") or None
    if classes is not None and n is not None and len(classes) != n:
        raise WireError(f"aux_outputs.object_classes: {len(classes)} names for {n} objects")
    motion = _optional_array(aux, "future_trajs", 4, n)
    chosen = aux.get("bridgead_chosen_mode")
    polylines = aux.get("bridgead_map_polylines")
    return PlanAux(
        boxes=boxes, box_scores=scores, box_classes=list(classes) if classes is not None else None,
        track_ids=None if ids is None else ids.astype(np.int64),
        motion=motion, motion_scores=_optional_array(aux, "bridgead_motion_scores", 2, n),
        plan_modes=_optional_array(aux, "bridgead_plan_modes", 3),
        plan_scores=_optional_array(aux, "bridgead_plan_scores", 1),
        chosen_mode=None if chosen is None else int(chosen),
        map_polylines=None if polylines is None else [np.asarray(p, dtype=float) for p in polylines],
        map_classes=aux.get("bridgead_map_classes"),
        map_scores=_optional_array(aux, "bridgead_map_scores", 1),
        plan_mode_commands=(None if aux.get("bridgead_plan_mode_commands") is None
                            else np.asarray(aux["bridgead_plan_mode_commands"], dtype=np.int64)),
    )
