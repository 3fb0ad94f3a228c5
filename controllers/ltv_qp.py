"""The LTV-MPC quadratic program: fixed sparse pattern, assembled once, updated every step.

Decision vector w = [z_0, ..., z_N, u_0, ..., u_{N-1}] (states and inputs, the sparse
"multiple shooting" form), n = nx (N+1) + nu N. OSQP's form: min 1/2 w'Pw + q'w
subject to l <= A w <= u. Row blocks of A, in order:

| rows                       | what                                           | bounds            |
| -------------------------- | ---------------------------------------------- | ----------------- |
| nx (N+1) `dynamics`        | z_0 = z_init; z_{k+1} - A_k z_k - B_k u_k = c_k | equalities        |
| nu N `inputs`              | u_k                                            | actuator limits   |
| nu N `rates`               | u_0 (shifted by u_prev), u_k - u_{k-1}         | rate * h          |
| N n_obstacle_rows `obstacles` | g' [x_k, y_k, yaw_k], k = 1..N             | -inf..inf unused  |

The obstacle block is reserved at construction (n_obstacle_rows per horizon step, three
structural entries each on x_k, y_k, yaw_k) so collision-avoidance constraints can be
switched on and off without changing the pattern: `set_obstacle_rows(G, lower, upper)`
fills it for the next solve (rows with zero coefficients and infinite bounds are inactive).

Every step only the data change: P's position-error blocks (they rotate with the
reference heading), q, l, u, and A's -A_k / -B_k blocks; `update()` writes them
through precomputed CSC index maps and `OSQP.update(q, l, u, Px, Ax)`, never re-setup.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from controllers.config import MPCConfig
from controllers.models import VehicleModel
from controllers.mpc_common import HorizonReference, input_bounds, rate_bounds, stage_weights
from controllers.sparse_pattern import SparsePattern

INF = np.inf


@dataclass
class QPResult:
    status: str
    status_val: int
    solved: bool
    x: np.ndarray          # (n,) primal
    y: np.ndarray          # (m,) dual
    iterations: int
    solve_ms: float


class LTVQP:
    def __init__(self, config: MPCConfig, model: VehicleModel) -> None:
        self.c = config
        self.model = model
        nx, nu, N = model.nx, model.nu, config.horizon_steps
        self.nx, self.nu, self.N = nx, nu, N
        self.n_obs = config.n_obstacle_rows
        self.nz = nx * (N + 1)
        self.n = self.nz + nu * N
        self.r_inputs = self.nz
        self.r_rates = self.r_inputs + nu * N
        self.r_obs = self.r_rates + nu * N
        self.m = self.r_obs + N * self.n_obs
        i = model.idx
        self._ix, self._iy, self._iyaw, self._iv = i.x, i.y, i.yaw, i.v
        self._build_A()
        self._build_P()
        self._h0 = config.dt
        self._set_constant_bounds()
        self.solver = osqp.OSQP()
        s = config.osqp
        self.solver.setup(self.P_pattern.matrix(self.Px), np.zeros(self.n), self.A_pattern.matrix(self.Ax),
                          self.l.copy(), self.u.copy(), eps_abs=s.eps_abs, eps_rel=s.eps_rel,
                          max_iter=s.max_iter, rho=s.rho, adaptive_rho=s.adaptive_rho, polishing=s.polish,
                          warm_starting=True, verbose=False, check_termination=10)
        self.q = np.zeros(self.n)
        self._obs_dirty = False
        self.last: QPResult | None = None
        # osqp 1.x's Python wrapper re-checks and copies on every update/solve; the data here
        # are already in OSQP's layout, so talk to the extension object directly when it exists
        self._raw = getattr(self.solver, "_solver", None)
        if not all(hasattr(self._raw, a) for a in ("update_data_vec", "update_data_mat", "solve", "info")):
            self._raw = None
        self._osqp_inf = float(osqp.constant("OSQP_INFTY")) if self._raw is not None else np.inf
        # q positions written every step
        k = np.arange(1, self.N + 1)
        self._q_x, self._q_y = self.z_col(k, self._ix), self.z_col(k, self._iy)
        self._q_yaw, self._q_v = self.z_col(k, self._iyaw), self.z_col(k, self._iv)
        self._q_steer = self.u_col(np.arange(self.N), 0)
        self._q_u0 = self.u_col(0, np.arange(self.nu))
        self._w_lon_sw = self.c.weights.longitudinal * self._stage_w
        self._w_lat_sw = self.c.weights.lateral * self._stage_w
        self._w_yaw_sw = 2 * self.c.weights.heading * self._stage_w
        self._w_v_sw = 2 * self.c.weights.speed * self._stage_w
        self._w_steer2 = 2 * self.c.weights.steer
        self._l_clip = np.empty(self.m)
        self._u_clip = np.empty(self.m)

    # -- structure --------------------------------------------------------------------
    def u_col(self, k: int | np.ndarray, j: int | np.ndarray) -> np.ndarray:
        return self.nz + np.asarray(k) * self.nu + np.asarray(j)

    def z_col(self, k: int | np.ndarray, i: int | np.ndarray) -> np.ndarray:
        return np.asarray(k) * self.nx + np.asarray(i)

    def _build_A(self) -> None:
        nx, nu, N = self.nx, self.nu, self.N
        pat = SparsePattern(self.m, self.n)
        eye_rows = np.arange(self.nz)
        self._a_eye = pat.add(eye_rows, eye_rows)                          # identity on every z_k
        k = np.arange(N)[:, None, None]
        ii = np.arange(nx)[None, :, None]
        jj_x = np.arange(nx)[None, None, :]
        jj_u = np.arange(nu)[None, None, :]
        self._a_A = pat.add((k + 1) * nx + ii, self.z_col(k, jj_x))         # (N, nx, nx)
        self._a_B = pat.add((k + 1) * nx + ii, self.u_col(k, jj_u))         # (N, nx, nu)
        kk = np.arange(N)[:, None]
        jj = np.arange(nu)[None, :]
        self._a_in = pat.add(self.r_inputs + kk * nu + jj, self.u_col(kk, jj))        # (N, nu)
        self._a_rate_plus = pat.add(self.r_rates + kk * nu + jj, self.u_col(kk, jj))  # (N, nu)
        k1 = np.arange(1, N)[:, None]
        self._a_rate_minus = pat.add(self.r_rates + k1 * nu + jj, self.u_col(k1 - 1, jj))  # (N-1, nu)
        if self.n_obs:
            ks = np.arange(N)[:, None, None]
            mm = np.arange(self.n_obs)[None, :, None]
            cols = np.array([self._ix, self._iy, self._iyaw])[None, None, :]
            self._a_obs = pat.add(self.r_obs + ks * self.n_obs + mm + 0 * cols, self.z_col(ks + 1, cols))
        pat.finalize()
        self.A_pattern = pat
        self.Ax = np.zeros(pat.nnz)
        self.Ax[pat.index(self._a_eye)] = 1.0
        self.Ax[pat.index(self._a_in)] = 1.0
        self.Ax[pat.index(self._a_rate_plus)] = 1.0
        self.Ax[pat.index(self._a_rate_minus)] = -1.0
        self._idx_A = pat.index(self._a_A)
        self._idx_B = pat.index(self._a_B)
        # A_all[i, k nx + j] -> Ax position of -A_k[i, j]; same for B: one gather per step
        kk3, ii3, jj3 = np.meshgrid(np.arange(N), np.arange(nx), np.arange(nx), indexing="ij")
        self._src_A = (ii3 * (nx * N) + kk3 * nx + jj3).ravel()
        self._dst_A = self._idx_A.ravel()
        kk3, ii3, jj3 = np.meshgrid(np.arange(N), np.arange(nx), np.arange(nu), indexing="ij")
        self._src_B = (ii3 * (nu * N) + kk3 * nu + jj3).ravel()
        self._dst_B = self._idx_B.ravel()
        self._idx_obs = pat.index(self._a_obs) if self.n_obs else None

    def _build_P(self) -> None:
        nu, N = self.nu, self.N
        w = self.c.weights
        pat = SparsePattern(self.n, self.n, upper_triangular=True)
        k = np.arange(1, N + 1)
        xs, ys = self.z_col(k, self._ix), self.z_col(k, self._iy)
        self._p_xx = pat.add(xs, xs)
        self._p_xy = pat.add(xs, ys) if self._ix < self._iy else pat.add(ys, xs)
        self._p_yy = pat.add(ys, ys)
        yaws, vs = self.z_col(k, self._iyaw), self.z_col(k, self._iv)
        self._p_yaw = pat.add(yaws, yaws)
        self._p_v = pat.add(vs, vs)
        kk = np.arange(N)[:, None]
        jj = np.arange(nu)[None, :]
        self._p_udiag = pat.add(self.u_col(kk, jj), self.u_col(kk, jj))             # (N, nu)
        k0 = np.arange(N - 1)[:, None]
        self._p_uoff = pat.add(self.u_col(k0, jj), self.u_col(k0 + 1, jj))          # (N-1, nu)
        pat.finalize()
        self.P_pattern = pat
        h = self.c.step_s
        sw = stage_weights(self.c)
        self._stage_w = sw
        Px = np.zeros(pat.nnz)
        Px[pat.index(self._p_yaw)] = 2 * w.heading * sw
        Px[pat.index(self._p_v)] = 2 * w.speed * sw
        rate_w = np.array([w.steer_rate, w.jerk]) / h ** 2
        diag = np.tile(2 * np.array([w.steer, w.accel]), (N, 1))
        counts = np.full((N, 1), 2.0)
        counts[-1] = 1.0                       # the last input has no successor
        self._rate_w = rate_w
        diag += 2 * rate_w[None, :] * counts
        Px[pat.index(self._p_udiag)] = diag
        Px[pat.index(self._p_uoff)] = -2 * rate_w[None, :]
        self.Px = Px
        self._idx_xx = pat.index(self._p_xx)
        self._idx_xy = pat.index(self._p_xy)
        self._idx_yy = pat.index(self._p_yy)

    def _set_constant_bounds(self) -> None:
        N = self.N
        self.l = np.zeros(self.m)
        self.u = np.zeros(self.m)
        lo, hi = input_bounds(self.c)
        self.l[self.r_inputs:self.r_rates] = np.tile(lo, N)
        self.u[self.r_inputs:self.r_rates] = np.tile(hi, N)
        rate = rate_bounds(self.c)
        steps = np.full(N, self.c.step_s)
        steps[0] = self._h0
        lim = (steps[:, None] * rate[None, :]).ravel()
        self._rate_lim = lim
        self.l[self.r_rates:self.r_obs] = -lim
        self.u[self.r_rates:self.r_obs] = lim
        self.l[self.r_obs:] = -INF
        self.u[self.r_obs:] = INF

    # -- per-step data ----------------------------------------------------------------
    def set_obstacle_rows(self, G: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """Fill the reserved obstacle rows for the next solve.

        G (N, n_obstacle_rows, 3): coefficients on (x_k, y_k, yaw_k) of stage k = 1..N;
        lower, upper (N, n_obstacle_rows): bounds (use -inf / inf and zero G to disable a row)."""
        if not self.n_obs:
            raise ValueError("this MPC was built with n_obstacle_rows = 0: no rows reserved")
        G = np.asarray(G, dtype=float)
        if G.shape != (self.N, self.n_obs, 3):
            raise ValueError(f"G has shape {G.shape}, need {(self.N, self.n_obs, 3)}")
        lower = np.broadcast_to(np.asarray(lower, dtype=float), (self.N, self.n_obs))
        upper = np.broadcast_to(np.asarray(upper, dtype=float), (self.N, self.n_obs))
        if not (np.all(np.isfinite(G)) and not np.any(np.isnan(lower)) and not np.any(np.isnan(upper))):
            raise ValueError("obstacle rows contain NaN")
        self.Ax[self._idx_obs] = G
        self.l[self.r_obs:] = lower.ravel()
        self.u[self.r_obs:] = upper.ravel()
        self._obs_dirty = True

    def clear_obstacle_rows(self) -> None:
        if self.n_obs and self._obs_dirty:
            self.Ax[self._idx_obs] = 0.0
            self.l[self.r_obs:] = -INF
            self.u[self.r_obs:] = INF
            self._obs_dirty = False

    def update(self, z0: np.ndarray, A_all: np.ndarray, B_all: np.ndarray, C_all: np.ndarray,
               ref: HorizonReference, u_prev: np.ndarray) -> None:
        """Write this step's data. A_all (nx, nx N), B_all (nx, nu N), C_all (nx, N) as
        returned by the model's rollout function; u_prev (nu,) the last applied input."""
        nx, nu = self.nx, self.nu
        # dynamics values
        self.Ax[self._dst_A] = -np.ravel(A_all)[self._src_A]
        self.Ax[self._dst_B] = -np.ravel(B_all)[self._src_B]
        self.l[:nx] = z0
        self.u[:nx] = z0
        cz = C_all.T.ravel()
        self.l[nx:self.nz] = cz
        self.u[nx:self.nz] = cz
        # first rate row is u_0 - u_prev
        self.l[self.r_rates:self.r_rates + nu] = u_prev - self._rate_lim[:nu]
        self.u[self.r_rates:self.r_rates + nu] = u_prev + self._rate_lim[:nu]
        # position error in the reference frame: Q = R' diag(w_lon, w_lat) R
        c, s = np.cos(ref.yaw), np.sin(ref.yaw)
        cc, ss, cs = c * c, s * s, c * s
        wl, wt = self._w_lon_sw, self._w_lat_sw
        qxx = wl * cc + wt * ss
        qxy = (wl - wt) * cs
        qyy = wl * ss + wt * cc
        self.Px[self._idx_xx] = 2 * qxx
        self.Px[self._idx_xy] = 2 * qxy
        self.Px[self._idx_yy] = 2 * qyy
        q = self.q
        q.fill(0.0)
        xr, yr = ref.xy[:, 0], ref.xy[:, 1]
        q[self._q_x] = -2 * (qxx * xr + qxy * yr)
        q[self._q_y] = -2 * (qxy * xr + qyy * yr)
        q[self._q_yaw] = -self._w_yaw_sw * ref.yaw
        q[self._q_v] = -self._w_v_sw * ref.v
        q[self._q_steer] = -self._w_steer2 * ref.delta_ff
        q[self._q_u0] -= 2 * self._rate_w * u_prev
        if self._raw is not None:
            inf = self._osqp_inf
            np.maximum(self.l, -inf, out=self._l_clip)
            np.minimum(self.u, inf, out=self._u_clip)
            self._raw.update_data_vec(q=q, l=self._l_clip, u=self._u_clip)
            self._raw.update_data_mat(P_x=self.Px, P_i=None, A_x=self.Ax, A_i=None)
        else:
            self.solver.update(q=q, l=self.l, u=self.u, Px=self.Px, Ax=self.Ax)

    def warm_start(self, x: np.ndarray | None, y: np.ndarray | None = None) -> None:
        if x is not None and y is not None:
            self.solver.warm_start(x=x, y=y)
        elif x is not None:
            self.solver.warm_start(x=x)

    def solve(self) -> QPResult:
        if self._raw is not None:
            self._raw.solve()
            info = self._raw.info
            sol_x, sol_y = self._raw.solution.x, self._raw.solution.y
        else:
            res = self.solver.solve(raise_error=False)
            info, sol_x, sol_y = res.info, res.x, res.y
        val = int(info.status_val)
        x = np.array(sol_x, dtype=float) if sol_x is not None else np.full(self.n, np.nan)
        y = np.array(sol_y, dtype=float) if sol_y is not None else np.full(self.m, np.nan)
        solved = val in (osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE) \
            and bool(np.all(np.isfinite(x)))
        self.last = QPResult(status=str(info.status), status_val=val, solved=solved, x=x, y=y,
                             iterations=int(info.iter), solve_ms=float(info.solve_time) * 1e3)
        return self.last

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Z (nx, N+1), U (nu, N)) from a primal vector."""
        Z = x[:self.nz].reshape(self.N + 1, self.nx).T
        U = x[self.nz:].reshape(self.N, self.nu).T
        return Z, U

    def pack(self, Z: np.ndarray, U: np.ndarray) -> np.ndarray:
        return np.concatenate([Z.T.ravel(), U.T.ravel()])

    def matrices(self) -> tuple[sp.csc_matrix, np.ndarray, sp.csc_matrix, np.ndarray, np.ndarray]:
        """The QP as last updated: (P upper triangle, q, A, l, u), for checks against a dense solve."""
        return (self.P_pattern.matrix(self.Px.copy()), self.q.copy(), self.A_pattern.matrix(self.Ax.copy()),
                self.l.copy(), self.u.copy())
