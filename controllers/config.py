"""Validated configurations of the trackers and the vehicle model they assume.

Every config is a pydantic model with `extra="forbid"`, so a misspelt key or an
out-of-range weight or limit is an error naming the field. Shipped defaults live in
`controllers/configs/<tracker>.yaml`; the vehicle parameters identified on the MuJoCo car
live in `controllers/configs/vehicle.yaml` and are used by any config that does not
carry its own `vehicle` section.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

CONFIG_DIR = Path(__file__).resolve().parent / "configs"


class ConfigError(ValueError):
    """A controller config file that cannot be used; the message names file and field."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class VehicleParams(_Strict):
    """What the trackers assume about the car (bicycle equivalent, rear-axle reference point).

    Kinematic model: yaw_rate = v * tan(steering) / (wheelbase + understeer * v^2);
    steering and acceleration follow their commands as first-order lags. The dynamic
    model adds mass, yaw inertia, axle distances and linear cornering stiffnesses.
    """

    wheelbase_m: float = Field(2.7, gt=0.5, lt=10.0)
    understeer_s2pm: float = Field(0.0, ge=-0.05, le=0.5)  # s^2/m, in wheelbase + K v^2
    steer_tau_s: float = Field(0.1, ge=0.0, le=2.0)
    accel_tau_s: float = Field(0.2, ge=0.0, le=2.0)
    accel_gain: float = Field(1.0, gt=0.2, le=2.0)          # steady-state achieved / requested
    max_steer_rad: float = Field(0.5, gt=0.0, le=1.2)
    max_steer_rate_radps: float = Field(0.8, gt=0.0, le=10.0)
    max_accel_mps2: float = Field(3.0, gt=0.0, le=15.0)
    max_decel_mps2: float = Field(8.0, gt=0.0, le=15.0)
    max_jerk_mps3: float = Field(10.0, gt=0.0, le=200.0)
    # dynamic bicycle (linear tyres)
    mass_kg: float = Field(1500.0, gt=50.0, le=50000.0)
    yaw_inertia_kgm2: float = Field(2500.0, gt=10.0, le=500000.0)
    cg_to_front_m: float = Field(1.35, gt=0.1, lt=10.0)
    cornering_front_npr: float = Field(80000.0, gt=1000.0, le=2e6)   # N/rad, per axle
    cornering_rear_npr: float = Field(80000.0, gt=1000.0, le=2e6)    # N/rad, per axle
    # how these numbers were obtained (identification command, fit residuals, date)
    provenance: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _geometry(self) -> VehicleParams:
        if self.cg_to_front_m >= self.wheelbase_m:
            raise ValueError(f"cg_to_front_m ({self.cg_to_front_m}) must be less than wheelbase_m "
                             f"({self.wheelbase_m})")
        return self

    @property
    def cg_to_rear_m(self) -> float:
        return self.wheelbase_m - self.cg_to_front_m


@functools.lru_cache(maxsize=32)
def _parse_yaml(text: str) -> Any:
    return yaml.safe_load(text)


def _load_yaml(text: str) -> Any:
    """yaml.safe_load(text), parsed once per distinct text in the process: every tracker a
    campaign builds loads its config and vehicle.yaml, and parsing them costs far more than
    validating. Keyed by the content (a file edited in between is parsed afresh); each call
    gets its own copy, so a caller that changes the data cannot change what later ones see."""
    return copy.deepcopy(_parse_yaml(text))


def default_vehicle() -> VehicleParams:
    path = CONFIG_DIR / "vehicle.yaml"
    if not path.exists():
        return VehicleParams()
    return VehicleParams(**(_load_yaml(path.read_text()) or {}))


class SpeedPIDConfig(_Strict):
    kp: float = Field(1.5, ge=0.0, le=20.0)
    preview_s: float = Field(0.3, ge=0.0, le=2.0)
    ki: float = Field(0.1, ge=0.0, le=20.0)
    kd: float = Field(0.0, ge=0.0, le=20.0)
    k_station: float = Field(0.5, ge=0.0, le=10.0)   # 1/s^2: pulls the car to its timed position
    feedforward: bool = False                         # add the reference acceleration (spiky on 2 Hz plans)
    integral_limit: float = Field(3.0, gt=0.0, le=50.0)


class PurePursuitConfig(_Strict):
    kind: Literal["pure_pursuit"] = "pure_pursuit"
    dt: float = Field(0.05, gt=0.0, le=1.0)
    lookahead_min_m: float = Field(3.0, gt=0.1, le=50.0)
    lookahead_gain_s: float = Field(0.6, ge=0.0, le=5.0)      # lookahead = min + gain * v
    latency_comp_s: float = Field(0.0, ge=0.0, le=1.0)        # predict the pose this far ahead
    speed: SpeedPIDConfig = SpeedPIDConfig()
    tuned: dict[str, Any] = Field(default_factory=dict)       # figures reached by `bridgead tune`
    vehicle: VehicleParams = Field(default_factory=default_vehicle)


class StanleyConfig(_Strict):
    kind: Literal["stanley"] = "stanley"
    dt: float = Field(0.05, gt=0.0, le=1.0)
    k_gain: float = Field(1.0, gt=0.0, le=50.0)               # cross-track gain, 1/s
    k_soft_mps: float = Field(1.0, gt=0.0, le=20.0)           # softening speed
    k_yaw_rate: float = Field(0.0, ge=0.0, le=5.0)            # yaw-rate damping, s
    curvature_feedforward: bool = True                        # add atan(L_eff kappa) of the path
    latency_comp_s: float = Field(0.0, ge=0.0, le=1.0)
    speed: SpeedPIDConfig = SpeedPIDConfig()
    tuned: dict[str, Any] = Field(default_factory=dict)       # figures reached by `bridgead tune`
    vehicle: VehicleParams = Field(default_factory=default_vehicle)


class MPCWeights(_Strict):
    lateral: float = Field(10.0, ge=0.0, le=1e6)
    longitudinal: float = Field(1.0, ge=0.0, le=1e6)
    heading: float = Field(5.0, ge=0.0, le=1e6)
    speed: float = Field(1.0, ge=0.0, le=1e6)
    steer: float = Field(0.1, ge=0.0, le=1e6)
    accel: float = Field(0.05, ge=0.0, le=1e6)
    steer_rate: float = Field(1.0, ge=0.0, le=1e6)
    jerk: float = Field(0.05, ge=0.0, le=1e6)
    terminal: float = Field(2.0, ge=0.0, le=1e3)   # multiplies the tracking weights at the last step


class OSQPSettings(_Strict):
    eps_abs: float = Field(1e-4, gt=0.0, le=1.0)
    eps_rel: float = Field(1e-4, gt=0.0, le=1.0)
    max_iter: int = Field(200, ge=10, le=100000)
    rho: float = Field(0.1, gt=0.0, le=1e6)
    adaptive_rho: bool = True
    polish: bool = False


class MPCConfig(_Strict):
    kind: Literal["mpc", "nmpc"] = "mpc"
    dt: float = Field(0.05, gt=0.0, le=1.0)                   # control period, s
    horizon_steps: int = Field(20, ge=2, le=200)
    step_s: float = Field(0.1, gt=0.0, le=1.0)               # model discretisation step
    model: Literal["kinematic", "dynamic"] = "kinematic"
    integrator_substeps: int = Field(2, ge=1, le=20)
    n_obstacle_rows: int = Field(0, ge=0, le=20)             # reserved inequality rows per horizon step
    sqp_iterations: int = Field(1, ge=1, le=10)              # relinearisations per control step
    codegen: bool = True                                      # compile the linearisation to C (background)
    weights: MPCWeights = MPCWeights()
    osqp: OSQPSettings = OSQPSettings()
    ipopt_max_iter: int = Field(100, ge=1, le=10000)          # nmpc only
    ipopt_tol: float = Field(1e-6, gt=0.0, le=1.0)            # nmpc only
    tuned: dict[str, Any] = Field(default_factory=dict)       # figures reached by `bridgead tune`
    vehicle: VehicleParams = Field(default_factory=default_vehicle)

    @model_validator(mode="after")
    def _limits(self) -> MPCConfig:
        if self.horizon_steps * self.step_s < 0.5:
            raise ValueError(f"horizon_steps * step_s = {self.horizon_steps * self.step_s:.2f} s: "
                             f"need at least 0.5 s of preview")
        return self


CONFIG_TYPES: dict[str, type[_Strict]] = {
    "pure_pursuit": PurePursuitConfig,
    "stanley": StanleyConfig,
    "mpc": MPCConfig,
    "nmpc": MPCConfig,
}


def _format_errors(exc: ValidationError, source: str) -> str:
    parts = []
    for err in exc.errors():
        where = ".".join(str(p) for p in err["loc"]) or "(top level)"
        parts.append(f"{where}: {err['msg']}")
    return f"invalid controller config {source}: " + "; ".join(parts)


def parse_config(name: str, data: dict[str, Any], source: str = "<dict>") -> Any:
    """Validate a config dict for tracker `name`; ConfigError names the bad field."""
    if name not in CONFIG_TYPES:
        raise ConfigError(f"unknown tracker {name!r}; known: {sorted(CONFIG_TYPES)}")
    if not isinstance(data, dict):
        raise ConfigError(f"invalid controller config {source}: top level must be a mapping")
    data = dict(data)
    if name in ("mpc", "nmpc"):
        data["kind"] = name
    try:
        return CONFIG_TYPES[name](**data)
    except ValidationError as exc:
        raise ConfigError(_format_errors(exc, source)) from None
    except TypeError as exc:
        raise ConfigError(f"invalid controller config {source}: {exc}") from None


def load_config(name: str, path: str | Path | None = None) -> Any:
    """The config of tracker `name` from `path`, or the shipped default."""
    if path is None:
        path = CONFIG_DIR / f"{name}.yaml"
        if name == "nmpc" and not path.exists():
            # the reference NMPC solves the same problem as the MPC: same weights and limits
            path = CONFIG_DIR / "mpc.yaml"
        if not path.exists():
            return parse_config(name, {}, "<defaults>")
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"controller config {path} does not exist")
    try:
        data = _load_yaml(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"controller config {path} is not valid YAML: {exc}") from None
    return parse_config(name, data, str(path))


def dump_config(config: BaseModel, include_vehicle: bool = False) -> str:
    """YAML text of a config, round-trippable through `load_config`. Without
    `include_vehicle` the `vehicle` section is left out, so the file keeps using the
    identified parameters in configs/vehicle.yaml."""
    data = config.model_dump(mode="json")
    if not include_vehicle:
        data.pop("vehicle", None)
    return yaml.safe_dump(data, sort_keys=False)
