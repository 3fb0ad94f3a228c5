"""The linear time-varying MPC: CasADi linearisation along the shifted previous solution,
one sparse QP with a fixed pattern, solved by OSQP, updated and warm-started every step.

Per control step (20 Hz):
1. sample the reference at the N stage times (controllers.mpc_common);
2. shift the previous input plan by the elapsed time, roll the model out from the
   current state with it and take the Jacobians along that rollout (one CasADi call);
3. write the new data into the QP (q, l, u, Px, Ax) and warm-start it with the shifted
   rollout; 4. solve; apply u_0.
When OSQP does not solve (infeasible, maximum iterations, NaN), the tracker applies the
previous solution's input for the current time once, then brakes with the steering
held (`TrackerBase._fallback`), and reports the status.

Collision-avoidance rows: with `n_obstacle_rows > 0` the QP reserves that many
inequality rows per horizon step; `obstacle_rows(obstacles, Z, times)` turns predicted
obstacles into half-planes (override it for another formulation) and
`LTVQP.set_obstacle_rows` fills them.
"""

from __future__ import annotations

import math
import time

import numpy as np

from controllers.config import MPCConfig
from controllers.interface import Actuation, PredictedObstacle, TrackerStepInfo, VehicleState
from controllers.ltv_qp import LTVQP
from controllers.models import VehicleModel
from controllers.mpc_common import HorizonReference, horizon_reference, shift_inputs
from controllers.timed_path import TimedPath
from controllers.tracker_base import FALLBACK_DECEL_MPS2, TrackerBase

EGO_RADIUS_M = 1.4          # circle around the car's centre used by the default obstacle rows
FALLBACK_HOLD_STEPS = 1     # control steps the previous plan is followed before braking


class LTVMPC(TrackerBase):
    name = "mpc"

    def __init__(self, config: MPCConfig) -> None:
        super().__init__(config)
        self.model = VehicleModel.shared(config.vehicle, config.model)
        self.N, self.h = config.horizon_steps, config.step_s
        self.rollout = self.model.rollout_numpy(self.h, config.integrator_substeps, self.N,
                                                compile_c=config.codegen)
        self.qp = LTVQP(config, self.model)
        self._U: np.ndarray | None = None       # last good input plan (nu, N)
        self._t_plan = 0.0                       # when it was made
        self._y: np.ndarray | None = None
        self._zero_y = np.zeros(self.qp.m)
        self._a_est: float | None = None

    def wait_compiled(self, timeout: float | None = None) -> bool:
        """Block until the compiled linearisation is in use; True if it is (see casadi_codegen)."""
        return self.rollout.fast.wait(timeout)

    def _reset(self, state: VehicleState) -> None:
        self._U = None
        self._y = None
        self._a_est = None
        self.qp.solver.warm_start(x=np.zeros(self.qp.n), y=np.zeros(self.qp.m))

    # -- the step ---------------------------------------------------------------------
    def _initial_inputs(self, ref: HorizonReference, t_now: float) -> np.ndarray:
        if self._U is None:
            return np.stack([ref.delta_ff, np.zeros(self.N)])
        return shift_inputs(self._U, self._t_plan, t_now, self.h)

    def _control(self, state: VehicleState, path: TimedPath,
                 obstacles: list[PredictedObstacle] | None) -> tuple[Actuation, TrackerStepInfo]:
        t_start = time.perf_counter()
        cpu_start = time.process_time()
        t_now = state.t
        ref = horizon_reference(path, t_now, self.config, state.yaw)
        z0 = self.model.state_vector(state, self._a_est)
        U = self._initial_inputs(ref, t_now)
        u_prev = np.array([self._last.steering, self._last.acceleration])
        total_iter = 0
        timings = {"linearise_ms": 0.0, "update_ms": 0.0, "osqp_ms": 0.0}
        res = None
        for it in range(self.config.sqp_iterations):
            t0 = time.perf_counter()
            Z, A_all, B_all, C_all = self.rollout(z0, U)
            t1 = time.perf_counter()
            self._obstacles_into_qp(obstacles, Z, t_now)      # rows first: update() sends all data
            self.qp.update(z0, A_all, B_all, C_all, ref, u_prev)
            if it == 0:
                # warm start: the shifted previous plan rolled out from the current state
                self.qp.warm_start(self.qp.pack(Z, U), self._y if self._y is not None else self._zero_y)
            t2 = time.perf_counter()
            res = self.qp.solve()
            t3 = time.perf_counter()
            timings["linearise_ms"] += (t1 - t0) * 1e3
            timings["update_ms"] += (t2 - t1) * 1e3
            timings["osqp_ms"] += (t3 - t2) * 1e3
            total_iter += res.iterations
            if not res.solved:
                break
            Z_sol, U = self.qp.split(res.x)
        step_ms = (time.perf_counter() - t_start) * 1e3
        info = TrackerStepInfo(solve_ms=step_ms, iterations=total_iter, extra=dict(timings))
        # CPU time of the process (all threads): the step's own cost, without time spent preempted
        info.extra["cpu_ms"] = (time.process_time() - cpu_start) * 1e3
        info.extra["osqp_status"] = res.status
        if not res.solved:
            info.status = f"fallback: osqp {res.status}"
            info.predicted_xy = None
            # the solver's internal iterate may be garbage now: restart from zero duals
            self._y = None
            return Actuation(math.nan, math.nan), info
        Z_sol, U_sol = self.qp.split(res.x)
        self._U, self._t_plan, self._y = U_sol.copy(), t_now, res.y.copy()
        i = self.model.idx
        info.predicted_xy = np.stack([Z_sol[i.x], Z_sol[i.y]], axis=1)       # (N+1, 2)
        info.extra["predicted_v"] = Z_sol[i.v].copy()
        info.status = "ok"
        steer, accel = float(U_sol[0, 0]), float(U_sol[1, 0])
        self._a_est = self._predict_accel(z0[i.a], accel)
        return Actuation(steer, accel), info

    def _predict_accel(self, a0: float, a_cmd: float) -> float:
        """The lagged acceleration state one control period from now (exact lag)."""
        veh = self.vehicle
        target = veh.accel_gain * a_cmd
        if veh.accel_tau_s <= 1e-6:
            return target
        return target + (a0 - target) * math.exp(-self.dt / veh.accel_tau_s)

    def _fallback_action(self, state: VehicleState) -> Actuation:
        # first the previous plan's input for now, then brake with the steering held
        if self._U is not None and self._fallback_steps < FALLBACK_HOLD_STEPS:
            u = shift_inputs(self._U, self._t_plan, state.t, self.h)[:, 0]
            if np.all(np.isfinite(u)):
                self._a_est = None
                return Actuation(float(u[0]), float(u[1]))
        self._a_est = None
        accel = -FALLBACK_DECEL_MPS2 if state.vx > 0.05 else 0.0
        return Actuation(self._last.steering, accel)

    # -- obstacle rows ------------------------------------------------------------------
    def _obstacles_into_qp(self, obstacles: list[PredictedObstacle] | None, Z: np.ndarray,
                           t_now: float) -> None:
        if not self.qp.n_obs:
            return
        if not obstacles:
            self.qp.clear_obstacle_rows()
            return
        times = t_now + self.h * np.arange(1, self.N + 1)
        G, lower, upper = self.obstacle_rows(obstacles, Z, times)
        self.qp.set_obstacle_rows(G, lower, upper)

    def obstacle_rows(self, obstacles: list[PredictedObstacle], Z: np.ndarray, times: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Half-planes keeping a circle around the car's centre clear of each obstacle's
        bounding circle, linearised at the rollout Z (nx, N+1). Returns G (N, n_obs, 3) on
        (x_k, y_k, yaw_k), lower and upper (N, n_obs). The nearest n_obstacle_rows obstacles
        per stage get a row; the rest of the rows stay inactive."""
        n_obs, N = self.qp.n_obs, self.N
        i = self.model.idx
        d = self.vehicle.wheelbase_m / 2             # car centre ahead of the rear axle
        G = np.zeros((N, n_obs, 3))
        lower = np.full((N, n_obs), -np.inf)
        upper = np.full((N, n_obs), np.inf)
        for k in range(N):
            xb, yb, yawb = Z[i.x, k + 1], Z[i.y, k + 1], Z[i.yaw, k + 1]
            centre = np.array([xb + d * math.cos(yawb), yb + d * math.sin(yawb)])
            rows = []
            for ob in obstacles:
                o = np.array([np.interp(times[k], ob.t, ob.xy[:, 0]), np.interp(times[k], ob.t, ob.xy[:, 1])])
                gap = centre - o
                dist = float(np.hypot(*gap))
                rows.append((dist, o, gap / max(dist, 1e-6), 0.5 * math.hypot(ob.length, ob.width)))
            rows.sort(key=lambda r: r[0])
            for m, (_, o, n, radius) in enumerate(rows[:n_obs]):
                # n' (p + d [cos yaw, sin yaw]) >= n' o + r, linearised in yaw around yawb
                dyaw = d * np.array([-math.sin(yawb), math.cos(yawb)])
                G[k, m] = [n[0], n[1], float(n @ dyaw)]
                const = float(n @ (d * np.array([math.cos(yawb), math.sin(yawb)]) - dyaw * yawb))
                lower[k, m] = float(n @ o) + radius + EGO_RADIUS_M - const
        return G, lower, upper
