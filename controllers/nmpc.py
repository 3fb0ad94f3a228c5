"""The nonlinear MPC on CasADi + IPOPT: the reference for optimality and speed.

Same model (the CasADi discretisation of controllers.models), horizon, costs and limits
as the LTV-MPC (see controllers.mpc_common); multiple shooting with the states and
inputs as variables, warm-started every step from its previous solution shifted in time
(primal and multipliers). A solve that IPOPT does not finish falls back like the MPC.
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from controllers.config import MPCConfig
from controllers.interface import Actuation, PredictedObstacle, TrackerStepInfo, VehicleState
from controllers.models import VehicleModel
from controllers.mpc_common import horizon_reference, input_bounds, rate_bounds, shift_inputs, stage_weights
from controllers.timed_path import TimedPath
from controllers.tracker_base import FALLBACK_DECEL_MPS2, TrackerBase

ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class NMPC(TrackerBase):
    name = "nmpc"
    _solvers: dict[str, tuple] = {}     # built problems per config, shared in the process

    def __init__(self, config: MPCConfig) -> None:
        super().__init__(config)
        self.model = VehicleModel.shared(config.vehicle, config.model)
        self.N, self.h = config.horizon_steps, config.step_s
        self._build()
        self._U: np.ndarray | None = None
        self._t_plan = 0.0
        self._lam_g: np.ndarray | None = None
        self._lam_x: np.ndarray | None = None
        self._a_est: float | None = None

    def _build(self) -> None:
        key = self.config.model_dump_json(exclude={"tuned": True, "vehicle": {"provenance"}})
        if key not in NMPC._solvers:
            self._build_problem()
            NMPC._solvers[key] = (self.solver, self.lbx, self.ubx, self.lbg, self.ubg, self.n_dyn,
                                  self.rollout)
        (self.solver, self.lbx, self.ubx, self.lbg, self.ubg, self.n_dyn,
         self.rollout) = NMPC._solvers[key]

    def _build_problem(self) -> None:
        m, c, N, h = self.model, self.config, self.N, self.h
        nx, nu = m.nx, m.nu
        w = c.weights
        step = m.step_function(h, c.integrator_substeps)
        Z = ca.SX.sym("Z", nx, N + 1)
        U = ca.SX.sym("U", nu, N)
        z0 = ca.SX.sym("z0", nx)
        ref = ca.SX.sym("ref", 5, N)          # x, y, yaw, v, delta_ff per stage
        u_prev = ca.SX.sym("u_prev", nu)
        i = m.idx
        sw = stage_weights(c)
        cost = 0
        g = [Z[:, 0] - z0]
        for k in range(N):
            zn = step(Z[:, k], U[:, k])[0]
            g.append(Z[:, k + 1] - zn)
            zk = Z[:, k + 1]
            ex, ey = zk[i.x] - ref[0, k], zk[i.y] - ref[1, k]
            cy, sy = ca.cos(ref[2, k]), ca.sin(ref[2, k])
            e_lon = cy * ex + sy * ey
            e_lat = -sy * ex + cy * ey
            cost += sw[k] * (w.lateral * e_lat ** 2 + w.longitudinal * e_lon ** 2
                             + w.heading * (zk[i.yaw] - ref[2, k]) ** 2
                             + w.speed * (zk[i.v] - ref[3, k]) ** 2)
            cost += w.steer * (U[0, k] - ref[4, k]) ** 2 + w.accel * U[1, k] ** 2
            prev = u_prev if k == 0 else U[:, k - 1]
            cost += w.steer_rate * ((U[0, k] - prev[0]) / h) ** 2 + w.jerk * ((U[1, k] - prev[1]) / h) ** 2
        rates = [U[:, 0] - u_prev] + [U[:, k] - U[:, k - 1] for k in range(1, N)]
        n_dyn = nx * (N + 1)
        x = ca.vertcat(ca.vec(Z), ca.vec(U))
        p = ca.vertcat(z0, ca.vec(ref), u_prev)
        nlp = {"x": x, "f": cost, "g": ca.vertcat(*g, *rates), "p": p}
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": c.ipopt_max_iter, "ipopt.tol": c.ipopt_tol,
                "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-3,
                "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6}
        self.solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
        lo, hi = input_bounds(c)
        rate = rate_bounds(c)
        self.lbx = np.concatenate([np.full(n_dyn, -np.inf), np.tile(lo, N)])
        self.ubx = np.concatenate([np.full(n_dyn, np.inf), np.tile(hi, N)])
        steps = np.full(N, h)
        steps[0] = c.dt
        lim = (steps[:, None] * rate[None, :]).ravel()
        self.lbg = np.concatenate([np.zeros(n_dyn), -lim])
        self.ubg = np.concatenate([np.zeros(n_dyn), lim])
        self.n_dyn = n_dyn
        self.rollout = m.rollout_function(h, c.integrator_substeps, N)

    def _reset(self, state: VehicleState) -> None:
        self._U = None
        self._lam_g = None
        self._lam_x = None
        self._a_est = None

    def _control(self, state: VehicleState, path: TimedPath,
                 obstacles: list[PredictedObstacle] | None) -> tuple[Actuation, TrackerStepInfo]:
        t_start = time.perf_counter()
        cpu_start = time.process_time()
        m, N = self.model, self.N
        t_now = state.t
        ref = horizon_reference(path, t_now, self.config, state.yaw)
        z0 = m.state_vector(state, self._a_est)
        if self._U is None:
            U = np.stack([ref.delta_ff, np.zeros(N)])
        else:
            U = shift_inputs(self._U, self._t_plan, t_now, self.h)
        Z = np.asarray(self.rollout(z0, U)[0])
        x0 = np.concatenate([Z.T.ravel(), U.T.ravel()])
        refmat = np.stack([ref.xy[:, 0], ref.xy[:, 1], ref.yaw, ref.v, ref.delta_ff])    # (5, N)
        u_prev = np.array([self._last.steering, self._last.acceleration])
        p = np.concatenate([z0, refmat.T.ravel(), u_prev])
        args = {"x0": x0, "p": p, "lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        if self._lam_g is not None:
            args["lam_g0"] = self._lam_g
            args["lam_x0"] = self._lam_x
        sol = self.solver(**args)
        stats = self.solver.stats()
        step_ms = (time.perf_counter() - t_start) * 1e3
        status = str(stats.get("return_status", "unknown"))
        info = TrackerStepInfo(solve_ms=step_ms, iterations=int(stats.get("iter_count", 0)),
                               extra={"ipopt_status": status,
                                      "cpu_ms": (time.process_time() - cpu_start) * 1e3})
        xs = np.asarray(sol["x"]).ravel()
        if status not in ACCEPTED or not np.all(np.isfinite(xs)):
            info.status = f"fallback: ipopt {status}"
            self._lam_g = self._lam_x = None
            return Actuation(math.nan, math.nan), info
        Zs = xs[:self.n_dyn].reshape(N + 1, m.nx).T
        Us = xs[self.n_dyn:].reshape(N, m.nu).T
        self._U, self._t_plan = Us.copy(), t_now
        self._lam_g = np.asarray(sol["lam_g"]).ravel()
        self._lam_x = np.asarray(sol["lam_x"]).ravel()
        i = m.idx
        info.predicted_xy = np.stack([Zs[i.x], Zs[i.y]], axis=1)
        veh = self.vehicle
        target = veh.accel_gain * float(Us[1, 0])
        self._a_est = target if veh.accel_tau_s <= 1e-6 else \
            target + (z0[i.a] - target) * math.exp(-self.dt / veh.accel_tau_s)
        return Actuation(float(Us[0, 0]), float(Us[1, 0])), info

    def _fallback_action(self, state: VehicleState) -> Actuation:
        if self._U is not None and self._fallback_steps < 1:
            u = shift_inputs(self._U, self._t_plan, state.t, self.h)[:, 0]
            if np.all(np.isfinite(u)):
                return Actuation(float(u[0]), float(u[1]))
        self._a_est = None
        return Actuation(self._last.steering, -FALLBACK_DECEL_MPS2 if state.vx > 0.05 else 0.0)
