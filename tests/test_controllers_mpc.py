"""The LTV-MPC: QP assembly against a dense KKT solve, fixed pattern, warm starts,
obstacle rows, fallbacks, and a long run with injected failures."""

import dataclasses
import math

import numpy as np
import pytest

from controllers import build_tracker
from controllers.bicycle_plant import BicyclePlant
from controllers.config import load_config, parse_config
from controllers.harness import plan_reference, run_tracking, start_state
from controllers.interface import Actuation, PredictedObstacle, Reference, VehicleState
from controllers.maneuvers import build_maneuver
from controllers.mpc import LTVMPC
from controllers.timed_path import TimedPath


def mpc_config(**changes):
    data = load_config("mpc").model_dump(mode="json")
    data.pop("tuned", None)
    for key, value in changes.items():
        target = data
        parts = key.split(".")
        for p in parts[:-1]:
            target = target[p]
        target[parts[-1]] = value
    return parse_config("mpc", data)


def straight_reference(t0: float, v: float = 10.0, y: float = 0.0) -> Reference:
    t = t0 + np.arange(0.0, 3.01, 0.5)
    return Reference(t=t, xy=np.stack([v * (t - t0), np.full(t.shape, y)], axis=1), v=None)


def dense_kkt_solution(qp, active_tol: float = 1e-7):
    """Solve the last-updated QP densely: the l == u rows and the rows OSQP reports active
    (non-zero dual) as equalities, one KKT solve; returns (x, A, l, u, rows kept as equalities)."""
    P_triu, q, A, lo, up = qp.matrices()
    P = P_triu.toarray()
    P = P + P.T - np.diag(np.diag(P))
    A = A.toarray()
    y = qp.last.y
    active = (lo == up) | (np.abs(y) > active_tol)
    rhs = np.where(y > 0, up, lo)[active]          # positive dual: upper bound active
    rhs = np.where((lo == up)[active], lo[active], rhs)
    Aeq = A[active]
    n = P.shape[0]
    K = np.block([[P, Aeq.T], [Aeq, np.zeros((Aeq.shape[0], Aeq.shape[0]))]])
    sol = np.linalg.lstsq(K, np.concatenate([-q, rhs]), rcond=None)[0]
    return sol[:n], A, lo, up, active


def test_qp_matches_a_dense_kkt_solve_of_the_same_problem():
    cfg = mpc_config(**{"osqp.eps_abs": 1e-8, "osqp.eps_rel": 1e-8, "osqp.max_iter": 50000,
                        "osqp.polish": True})
    tracker = LTVMPC(cfg)
    state = VehicleState(x=0.0, y=0.3, yaw=0.02, vx=10.0)
    tracker.reset(state)
    for k in range(3):    # the second and third solves go through the update path
        s = dataclasses.replace(state, t=0.05 * k, x=0.5 * k)
        tracker.step(s, straight_reference(0.0))
        assert tracker.last_info.status == "ok"
        x_dense, A, lo, up, active = dense_kkt_solution(tracker.qp)
        rows = A[~active] @ x_dense
        # the rows left out are satisfied, so the dense point is the QP's optimum
        assert np.all(rows >= lo[~active] - 1e-6) and np.all(rows <= up[~active] + 1e-6)
        np.testing.assert_allclose(tracker.qp.last.x, x_dense, atol=2e-4)
        if k == 0:
            assert np.count_nonzero(active) > np.count_nonzero(lo == up)   # a limit was active


def test_qp_sparsity_pattern_stays_fixed():
    tracker = build_tracker("mpc")
    tracker.reset(VehicleState(0.0, 0.0, 0.0, 10.0))
    P0, _, A0, _, _ = tracker.qp.matrices()
    plant = BicyclePlant(tracker.vehicle)
    traj = build_maneuver("double_lane_change", 12.0)
    run_tracking(plant, tracker, traj, duration_s=4.0)
    P1, _, A1, _, _ = tracker.qp.matrices()
    assert np.array_equal(P0.indices, P1.indices) and np.array_equal(P0.indptr, P1.indptr)
    assert np.array_equal(A0.indices, A1.indices) and np.array_equal(A0.indptr, A1.indptr)
    assert not np.allclose(A0.data, A1.data)   # the Jacobians did change


def test_warm_start_needs_fewer_iterations_than_cold():
    tracker = build_tracker("mpc")
    plant = BicyclePlant(tracker.vehicle)
    traj = build_maneuver("double_lane_change", 15.0)
    state = plant.reset(start_state(traj))
    tracker.reset(state)
    warm, cold = [], []
    import osqp
    for k in range(60):
        t = 0.05 * k
        state = dataclasses.replace(state, t=t)
        if k % 10 == 0:
            ref = plan_reference(traj, state, t)
        act = tracker.step(state, ref)
        warm.append(tracker.last_info.iterations)
        P, q, A, lo, up = tracker.qp.matrices()
        s = tracker.config.osqp
        solver = osqp.OSQP()
        solver.setup(P, q, A, lo, up, eps_abs=s.eps_abs, eps_rel=s.eps_rel, max_iter=s.max_iter, rho=s.rho,
                     adaptive_rho=s.adaptive_rho, polishing=False, verbose=False, check_termination=10)
        cold.append(solver.solve(raise_error=False).info.iter)
        state = plant.step(act, tracker.dt)
    assert sum(warm) < 0.7 * sum(cold), (sum(warm), sum(cold))


def test_tracks_a_lane_change_closely_on_the_test_plant():
    tracker = build_tracker("mpc")
    traj = build_maneuver("double_lane_change", 15.0)
    metrics, _ = run_tracking(BicyclePlant(tracker.vehicle), tracker, traj)
    assert metrics["fallback_steps"] == 0
    assert metrics["lateral_rms_m"] < 0.1 and metrics["speed_rms_mps"] < 0.1
    info = tracker.last_info
    assert info.predicted_xy.shape == (tracker.N + 1, 2) and info.iterations > 0 and info.solve_ms > 0


def test_solver_failure_holds_the_plan_then_brakes_and_reports():
    tracker = build_tracker("mpc")
    state = VehicleState(x=0.0, y=0.0, yaw=0.0, vx=10.0)
    tracker.reset(state)
    for k in range(4):
        good = tracker.step(dataclasses.replace(state, t=0.05 * k, x=0.5 * k), straight_reference(0.0, y=0.5))
    assert tracker.last_info.status == "ok"
    plan_u = tracker._U.copy()
    tracker.qp.solver.update_settings(max_iter=1, eps_abs=1e-12, eps_rel=1e-12)
    s4 = dataclasses.replace(state, t=0.2, x=2.0)
    first = tracker.step(s4, straight_reference(0.0, y=0.5))
    assert tracker.last_info.status.startswith("fallback: osqp") and "max" in tracker.last_info.status.lower()
    expected = np.interp(0.2, 0.15 + tracker.h * np.arange(tracker.N), plan_u[0])
    assert first.steering == pytest.approx(expected, abs=1e-9)     # the previous solution's input for now
    second = tracker.step(dataclasses.replace(s4, t=0.25, x=2.5), straight_reference(0.0, y=0.5))
    assert second.acceleration < -3.0 and second.steering == pytest.approx(first.steering)
    assert math.isfinite(good.steering)


class _ImpossibleRows(LTVMPC):
    """An obstacle formulation that cannot be met: x_k >= 10 km."""

    def obstacle_rows(self, obstacles, Z, times):
        G = np.zeros((self.N, self.qp.n_obs, 3))
        G[:, 0, 0] = 1.0
        lower = np.full((self.N, self.qp.n_obs), -np.inf)
        lower[:, 0] = 1e4
        return G, lower, np.full((self.N, self.qp.n_obs), np.inf)


def _obstacle_ahead(x: float, y: float = 0.0) -> PredictedObstacle:
    t = np.array([0.0, 10.0])
    return PredictedObstacle(t=t, xy=np.array([[x, y], [x, y]]), yaw=np.zeros(2), length=4.5, width=1.8)


def test_infeasible_qp_falls_back_and_recovers():
    tracker = _ImpossibleRows(mpc_config(n_obstacle_rows=1))
    state = VehicleState(0.0, 0.0, 0.0, 10.0)
    tracker.reset(state)
    tracker.step(state, straight_reference(0.0))
    assert tracker.last_info.status == "ok"
    tracker.step(dataclasses.replace(state, t=0.05), straight_reference(0.0),
                 obstacles=[_obstacle_ahead(30.0)])
    assert "infeasible" in tracker.last_info.status
    tracker.step(dataclasses.replace(state, t=0.1), straight_reference(0.0), obstacles=None)
    assert tracker.last_info.status == "ok"          # unused rows are inactive again


def test_obstacle_rows_keep_the_prediction_clear_of_an_obstacle():
    tracker = build_tracker("mpc", config=mpc_config(n_obstacle_rows=2))
    state = VehicleState(0.0, 0.0, 0.0, 10.0)
    tracker.reset(state)
    free = tracker.step(state, straight_reference(0.0))
    P0, _, A0, _, _ = tracker.qp.matrices()
    obstacle = _obstacle_ahead(22.0, 0.0)
    act = tracker.step(dataclasses.replace(state, t=0.05), straight_reference(0.0), obstacles=[obstacle])
    info = tracker.last_info
    _, _, A1, _, _ = tracker.qp.matrices()
    assert np.array_equal(A0.indices, A1.indices)                 # same pattern with rows in use
    assert info.status == "ok"
    centre = info.predicted_xy[1:] + tracker.vehicle.wheelbase_m / 2 * np.array([1.0, 0.0])
    gap = np.hypot(*(centre - obstacle.xy[0]).T)
    clearance = 0.5 * math.hypot(4.5, 1.8) + 1.4
    assert gap.min() > clearance - 0.3
    assert act.acceleration < free.acceleration or abs(act.steering) > abs(free.steering) + 0.01


def test_obstacle_rows_shape_is_checked():
    tracker = build_tracker("mpc", config=mpc_config(n_obstacle_rows=2))
    with pytest.raises(ValueError, match="shape"):
        tracker.qp.set_obstacle_rows(np.zeros((3, 2, 3)), 0.0, np.inf)
    with pytest.raises(ValueError, match="no rows reserved"):
        build_tracker("mpc").qp.set_obstacle_rows(np.zeros((20, 1, 3)), 0.0, 1.0)


def test_500_steps_with_injected_failures_never_raise():
    tracker = _ImpossibleRows(mpc_config(n_obstacle_rows=1))
    plant = BicyclePlant(tracker.vehicle)
    v = 10.0
    state = plant.reset(VehicleState(0.0, 0.0, 0.0, v))
    tracker.reset(state)
    statuses = []
    for k in range(500):
        t = 0.05 * k
        state = dataclasses.replace(state, t=t)
        if k % 10 == 0:
            times = t + np.arange(0.0, 3.01, 0.5)
            s0 = state.x
            xs = s0 + v * (times - t)
            ref = Reference(t=times, xy=np.stack([xs, 0.5 * np.sin(0.05 * xs)], axis=1))
        kind = k % 50
        if kind == 7:      # corrupt plan
            bad = Reference(t=ref.t, xy=np.where(np.arange(len(ref.t))[:, None] == 3, np.nan, ref.xy))
            act = tracker.step(state, bad)
        elif kind == 19:   # infeasible QP
            act = tracker.step(state, ref, obstacles=[_obstacle_ahead(state.x + 40.0)])
        elif kind == 31:   # solver stopped early
            tracker.qp.solver.update_settings(max_iter=1)
            act = tracker.step(state, ref)
            tracker.qp.solver.update_settings(max_iter=tracker.config.osqp.max_iter)
        elif kind == 43:   # non-finite measurement
            act = tracker.step(dataclasses.replace(state, vx=float("nan")), ref)
        else:
            act = tracker.step(state, ref)
        assert isinstance(act, Actuation) and math.isfinite(act.steering) and math.isfinite(act.acceleration)
        statuses.append(tracker.last_info.status)
        state = plant.step(act, tracker.dt)
    kinds = {s.split(":")[1].strip().split()[0] for s in statuses if s != "ok"}
    assert {"invalid", "osqp", "non-finite"} <= kinds, kinds
    assert statuses.count("ok") > 400
    path = TimedPath(ref, fallback_yaw=state.yaw)
    assert abs(path.project(np.array([state.x, state.y]))[1]) < 0.5   # still on the path at the end


def test_nan_obstacles_fall_back_instead_of_raising():
    tracker = build_tracker("mpc", config=mpc_config(n_obstacle_rows=1))
    state = VehicleState(0.0, 0.0, 0.0, 10.0)
    tracker.reset(state)
    bad = PredictedObstacle(t=np.array([0.0, 5.0]), xy=np.array([[np.nan, 0.0], [20.0, 0.0]]),
                            yaw=np.zeros(2), length=4.5, width=1.8)
    act = tracker.step(state, straight_reference(0.0), obstacles=[bad])
    status = tracker.last_info.status
    assert status.startswith("fallback: controller error") and "NaN" in status
    assert math.isfinite(act.steering) and act.acceleration < 0


def test_dynamic_bicycle_mpc_tracks_on_the_test_plant():
    data = mpc_config().model_dump(mode="json")
    data.update(model="dynamic", horizon_steps=8, integrator_substeps=4, codegen=False)
    data["vehicle"].update(cornering_front_npr=80000.0, cornering_rear_npr=90000.0)
    tracker = build_tracker("mpc", config=parse_config("mpc", data))
    assert tracker.model.nx == 8
    traj = build_maneuver("double_lane_change", 12.0)
    metrics, _ = run_tracking(BicyclePlant(tracker.vehicle), tracker, traj, duration_s=5.0)
    assert metrics["fallback_steps"] == 0 and metrics["lateral_rms_m"] < 0.2
