"""Vehicle models written symbolically in CasADi, discretised, and linearised along a rollout.

Both models use the rear-axle reference point of `VehicleState` and share two actuator
states that follow their commands as first-order lags (identified on the MuJoCo car):
    delta' = (delta_cmd - delta) / steer_tau,   a' = (accel_gain * a_cmd - a) / accel_tau.
Inputs u = [delta_cmd (rad), a_cmd (m/s^2)].

- kinematic: z = [x, y, yaw, v, delta, a];
  x' = v cos(yaw), y' = v sin(yaw), yaw' = v tan(delta) / (L + K v^2), v' = a
  (L the effective wheelbase, K the understeer gradient, both identified).
- dynamic: z = [x, y, yaw, vx, vy, r, delta, a], vy the lateral velocity at the rear
  axle; linear tyres F = C * slip at each axle (Rajamani, Vehicle Dynamics and Control,
  ch. 2), valid above walking speed (vx is floored at MIN_TYRE_SPEED_MPS in the slips).

Discretisation: RK4 over `substeps` substeps of the step h, where the two lag states are
not integrated but replaced by their exact exponential solution at the stage times, so
even a very short lag adds no stiffness.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from controllers.config import VehicleParams
from controllers.interface import VehicleState

MIN_TYRE_SPEED_MPS = 2.0


@dataclass(frozen=True)
class StateIndex:
    x: int
    y: int
    yaw: int
    v: int
    delta: int
    a: int
    vy: int | None = None
    r: int | None = None


class VehicleModel:
    """A CasADi bicycle model: `kind` 'kinematic' or 'dynamic', parameters `params`."""

    _shared: dict[tuple[str, str], VehicleModel] = {}

    @classmethod
    def shared(cls, params: VehicleParams, kind: str = "kinematic") -> VehicleModel:
        """One model per (parameters, kind) in the process, so its compiled functions are
        built once however many trackers a campaign creates."""
        key = (params.model_dump_json(exclude={"provenance"}), kind)
        if key not in cls._shared:
            cls._shared[key] = cls(params, kind)
        return cls._shared[key]

    def __init__(self, params: VehicleParams, kind: str = "kinematic") -> None:
        if kind not in ("kinematic", "dynamic"):
            raise ValueError(f"unknown model kind {kind!r}: kinematic | dynamic")
        self.p = params
        self.kind = kind
        if kind == "kinematic":
            self.idx = StateIndex(x=0, y=1, yaw=2, v=3, delta=4, a=5)
            self.nx = 6
        else:
            self.idx = StateIndex(x=0, y=1, yaw=2, v=3, vy=4, r=5, delta=6, a=7)
            self.nx = 8
        self.nu = 2
        self._functions: dict[tuple, ca.Function] = {}

    # -- continuous dynamics of the non-actuator states --------------------------------
    def _core_rates(self, z: ca.SX, delta: ca.SX, a: ca.SX) -> list[ca.SX]:
        """Time derivatives of the non-lag states, in state order (lag states excluded)."""
        p, i = self.p, self.idx
        yaw = z[i.yaw]
        if self.kind == "kinematic":
            v = z[i.v]
            yaw_rate = v * ca.tan(delta) / (p.wheelbase_m + p.understeer_s2pm * v * v)
            return [v * ca.cos(yaw), v * ca.sin(yaw), yaw_rate, a]
        vx, vy, r = z[i.v], z[i.vy], z[i.r]
        lf, lr, L = p.cg_to_front_m, p.cg_to_rear_m, p.wheelbase_m
        vx_t = ca.fmax(vx, MIN_TYRE_SPEED_MPS)
        # slip angles (small-angle form): front axle lateral velocity vy + L r, rear vy
        alpha_f = delta - (vy + L * r) / vx_t
        alpha_r = -vy / vx_t
        fyf = p.cornering_front_npr * alpha_f
        fyr = p.cornering_rear_npr * alpha_r
        # at the centre of gravity: m (vy_cg' + vx r) = Fyf cos(delta) + Fyr, Iz r' = lf Fyf - lr Fyr
        vy_cg_dot = (fyf * ca.cos(delta) + fyr) / p.mass_kg - vx * r
        r_dot = (lf * fyf * ca.cos(delta) - lr * fyr) / p.yaw_inertia_kgm2
        vy_dot = vy_cg_dot - lr * r_dot           # vy (rear axle) = vy_cg - lr r
        return [vx * ca.cos(yaw) - vy * ca.sin(yaw), vx * ca.sin(yaw) + vy * ca.cos(yaw), r,
                a + vy * r, vy_dot, r_dot]

    def _lag(self, start: ca.SX, target: ca.SX, tau: float, t: float) -> ca.SX:
        if tau <= 1e-6:
            return target
        return target + (start - target) * math.exp(-t / tau)

    def ode(self, z: ca.SX, u: ca.SX) -> ca.SX:
        """Continuous-time dz/dt (for tests and the NMPC's collocation-free use)."""
        i, p = self.idx, self.p
        rates = self._core_rates(z, z[i.delta], z[i.a])
        d_rate = (u[0] - z[i.delta]) / max(p.steer_tau_s, 1e-3)
        a_rate = (p.accel_gain * u[1] - z[i.a]) / max(p.accel_tau_s, 1e-3)
        return ca.vertcat(*rates, d_rate, a_rate)

    def discrete(self, z: ca.SX, u: ca.SX, h: float, substeps: int) -> ca.SX:
        """z after h seconds holding u: RK4 on the core states, exact lags."""
        i, p = self.idx, self.p
        n_core = self.nx - 2
        hs = h / substeps
        core = z[:n_core]
        delta0, a0 = z[i.delta], z[i.a]
        d_cmd, a_cmd = u[0], p.accel_gain * u[1]
        for k in range(substeps):
            t0 = k * hs

            def lags(t, t0=t0):
                return (self._lag(delta0, d_cmd, p.steer_tau_s, t0 + t),
                        self._lag(a0, a_cmd, p.accel_tau_s, t0 + t))

            def f(c, t, lags=lags):
                d, a = lags(t)
                zz = ca.vertcat(c, d, a)
                return ca.vertcat(*self._core_rates(zz, d, a))
            k1 = f(core, 0.0)
            k2 = f(core + hs / 2 * k1, hs / 2)
            k3 = f(core + hs / 2 * k2, hs / 2)
            k4 = f(core + hs * k3, hs)
            core = core + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        d_end, a_end = (self._lag(delta0, d_cmd, p.steer_tau_s, h), self._lag(a0, a_cmd, p.accel_tau_s, h))
        return ca.vertcat(core, d_end, a_end)

    # -- compiled functions ------------------------------------------------------------
    def step_function(self, h: float, substeps: int) -> ca.Function:
        """F(z (nx,), u (nu,)) -> (z_next (nx,), A (nx, nx), B (nx, nu))."""
        key = ("step", h, substeps)
        if key not in self._functions:
            z = ca.SX.sym("z", self.nx)
            u = ca.SX.sym("u", self.nu)
            zn = self.discrete(z, u, h, substeps)
            self._functions[key] = ca.Function("step", [z, u], [zn, ca.jacobian(zn, z), ca.jacobian(zn, u)])
        return self._functions[key]

    def rollout_function(self, h: float, substeps: int, horizon: int) -> ca.Function:
        """R(z0 (nx,), U (nu, N)) -> (Z (nx, N+1), A (nx, nx*N), B (nx, nu*N), C (nx, N)).

        Z is the rollout of U from z0; z_{k+1} ~= A_k z_k + B_k u_k + c_k around it. One
        call evaluates the whole horizon (one CasADi call per control step)."""
        key = ("rollout", h, substeps, horizon)
        if key not in self._functions:
            step = self.step_function(h, substeps)
            z0 = ca.SX.sym("z0", self.nx)
            U = ca.SX.sym("U", self.nu, horizon)
            zs, As, Bs, Cs = [z0], [], [], []
            z = z0
            for k in range(horizon):
                zn, Ak, Bk = step(z, U[:, k])
                As.append(Ak)
                Bs.append(Bk)
                Cs.append(zn - ca.mtimes(Ak, z) - ca.mtimes(Bk, U[:, k]))
                zs.append(zn)
                z = zn
            outs = [ca.horzcat(*zs), ca.horzcat(*As), ca.horzcat(*Bs), ca.horzcat(*Cs)]
            self._functions[key] = ca.Function("rollout", [z0, U], outs, {"cse": True})
            self._functions[("rollout_flat", h, substeps, horizon)] = ca.Function(
                "rollout_flat", [z0, U], [ca.horzcat(*outs)], {"cse": True})
        return self._functions[key]

    def rollout_numpy(self, h: float, substeps: int, horizon: int, compile_c: bool = True):
        """The rollout function with numpy in and out, all four outputs from one call
        (one evaluation and one dense conversion per control step), evaluated by
        compiled C once that is built (controllers.casadi_codegen.FastFunction)."""
        from controllers.casadi_codegen import FastFunction

        key = ("rollout_fast", h, substeps, horizon, compile_c)
        if key not in self._functions:
            self.rollout_function(h, substeps, horizon)
            self._functions[key] = FastFunction(self._functions[("rollout_flat", h, substeps, horizon)],
                                                compile_c=compile_c)
        fast = self._functions[key]
        nx, nu, n = self.nx, self.nu, horizon
        cuts = np.cumsum([n + 1, nx * n, nu * n])

        def call(z0: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
            out = fast(z0, U)[0]                            # (nx, (N+1) + nx N + nu N + N)
            return out[:, :cuts[0]], out[:, cuts[0]:cuts[1]], out[:, cuts[1]:cuts[2]], out[:, cuts[2]:]
        call.fast = fast  # type: ignore[attr-defined]
        return call

    # -- state conversion --------------------------------------------------------------
    def state_vector(self, state: VehicleState, accel_estimate: float | None = None) -> np.ndarray:
        """The model state (nx,) of a VehicleState; the lagged acceleration is taken from
        `accel_estimate` (the controller's own prediction) when given, the measured ax else."""
        i = self.idx
        z = np.zeros(self.nx)
        z[i.x], z[i.y], z[i.yaw], z[i.v] = state.x, state.y, state.yaw, state.vx
        z[i.delta] = state.steering
        z[i.a] = state.ax if accel_estimate is None else accel_estimate
        if self.kind == "dynamic":
            z[i.vy], z[i.r] = state.vy, state.yaw_rate
        return z
