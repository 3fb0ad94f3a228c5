"""CasADi vehicle models: Jacobians against finite differences, discretisation against a
fine integration of the ODE, and the rollout's affine linearisation."""

import casadi as ca
import numpy as np
import pytest

from controllers.config import VehicleParams
from controllers.interface import VehicleState
from controllers.models import VehicleModel

PARAMS = VehicleParams(wheelbase_m=2.7, understeer_s2pm=0.002, steer_tau_s=0.08, accel_tau_s=0.15,
                       accel_gain=0.95, cornering_front_npr=90000.0, cornering_rear_npr=110000.0)


def _point(model: VehicleModel) -> tuple[np.ndarray, np.ndarray]:
    z = np.zeros(model.nx)
    i = model.idx
    z[i.x], z[i.y], z[i.yaw], z[i.v], z[i.delta], z[i.a] = 3.0, -1.0, 0.4, 12.0, 0.05, 0.7
    if model.kind == "dynamic":
        z[i.vy], z[i.r] = 0.1, 0.2
    return z, np.array([0.08, -1.2])


@pytest.mark.parametrize("kind", ["kinematic", "dynamic"])
def test_step_jacobians_match_finite_differences(kind):
    model = VehicleModel(PARAMS, kind)
    step = model.step_function(0.1, 4)
    z, u = _point(model)
    f0, A, B = (np.asarray(o) for o in step(z, u))
    eps = 1e-6
    A_fd = np.zeros_like(A)
    for j in range(model.nx):
        dz = np.zeros(model.nx)
        dz[j] = eps
        A_fd[:, j] = (np.asarray(step(z + dz, u)[0]) - np.asarray(step(z - dz, u)[0])).ravel() / (2 * eps)
    B_fd = np.zeros_like(B)
    for j in range(model.nu):
        du = np.zeros(model.nu)
        du[j] = eps
        B_fd[:, j] = (np.asarray(step(z, u + du)[0]) - np.asarray(step(z, u - du)[0])).ravel() / (2 * eps)
    np.testing.assert_allclose(A, A_fd, atol=1e-6, rtol=1e-5)
    np.testing.assert_allclose(B, B_fd, atol=1e-6, rtol=1e-5)
    assert np.abs(B).max() > 0.01          # inputs do act within one step


@pytest.mark.parametrize("kind", ["kinematic", "dynamic"])
def test_discrete_step_matches_fine_integration_of_the_ode(kind):
    model = VehicleModel(PARAMS, kind)
    z_sym, u_sym = ca.SX.sym("z", model.nx), ca.SX.sym("u", model.nu)
    ode = ca.Function("ode", [z_sym, u_sym], [model.ode(z_sym, u_sym)])
    z, u = _point(model)
    h, n = 0.1, 2000
    zf = z.copy()
    for _ in range(n):          # forward Euler with a tiny step as the reference
        zf = zf + (h / n) * np.asarray(ode(zf, u)).ravel()
    zd = np.asarray(model.step_function(h, 4)(z, u)[0]).ravel()
    np.testing.assert_allclose(zd, zf, atol=2e-3)


def test_kinematic_model_follows_a_circle_of_the_understeered_radius():
    model = VehicleModel(PARAMS, "kinematic")
    v, delta = 10.0, 0.05
    z = np.array([0.0, 0.0, 0.0, v, delta, 0.0])
    step = model.step_function(0.1, 2)
    for _ in range(10):
        z = np.asarray(step(z, np.array([delta, 0.0]))[0]).ravel()
    expected_rate = v * np.tan(delta) / (PARAMS.wheelbase_m + PARAMS.understeer_s2pm * v * v)
    assert z[2] == pytest.approx(expected_rate * 1.0, rel=1e-6)


def test_rollout_is_consistent_with_its_affine_linearisation():
    model = VehicleModel(PARAMS, "kinematic")
    N = 8
    rollout = model.rollout_numpy(0.1, 2, N)
    z0, _ = _point(model)
    U = np.stack([np.linspace(0.0, 0.1, N), np.linspace(1.0, -2.0, N)])
    Z, A, B, C = rollout(z0, U)
    assert Z.shape == (model.nx, N + 1) and A.shape == (model.nx, model.nx * N)
    np.testing.assert_allclose(Z[:, 0], z0)
    for k in range(N):
        Ak = A[:, k * model.nx:(k + 1) * model.nx]
        Bk = B[:, k * model.nu:(k + 1) * model.nu]
        np.testing.assert_allclose(Ak @ Z[:, k] + Bk @ U[:, k] + C[:, k], Z[:, k + 1], atol=1e-9)


def test_state_vector_uses_the_estimate_for_the_lagged_acceleration():
    model = VehicleModel(PARAMS, "dynamic")
    s = VehicleState(x=1.0, y=2.0, yaw=0.3, vx=9.0, vy=0.2, yaw_rate=0.1, ax=5.0, steering=0.02)
    z = model.state_vector(s, accel_estimate=-1.0)
    i = model.idx
    assert (z[i.x], z[i.vy], z[i.r], z[i.delta], z[i.a]) == (1.0, 0.2, 0.1, 0.02, -1.0)
    assert model.state_vector(s)[i.a] == 5.0


def test_unknown_model_kind_is_rejected():
    with pytest.raises(ValueError, match="unknown model kind"):
        VehicleModel(PARAMS, "unicycle")


def test_compiled_rollout_is_bitwise_identical_to_casadi(tmp_path, monkeypatch):
    from controllers.casadi_codegen import FastFunction

    monkeypatch.setenv("BRIDGEAD_CACHE", str(tmp_path))
    model = VehicleModel(PARAMS, "kinematic")
    model.rollout_function(0.1, 2, 3)
    flat = model._functions[("rollout_flat", 0.1, 2, 3)]
    fast = FastFunction(flat)
    z0, _ = _point(model)
    U = np.array([[0.01, 0.03, -0.02], [0.5, -1.0, 2.0]])
    if not fast.wait(timeout=120):
        pytest.skip("no C compiler here: the tracker stays on CasADi's evaluation")
    assert fast.compiled and list(tmp_path.glob("casadi/*.so"))
    compiled = fast(z0, U)[0]
    reference = flat(z0, U).full()
    assert np.array_equal(compiled, reference)
    again = FastFunction(flat)            # a second user finds the cached library at once
    assert again.compiled
