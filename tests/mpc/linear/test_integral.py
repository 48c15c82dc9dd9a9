"""IntegralMPC (error-feedback integral states): zero offset under disturbances and mismatch, mechanics, validation."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, RecedeError, UnknownParameterError
from recede.estimation import KalmanFilter, LuenbergerObserver, SteadyStateKalmanFilter
from recede.mpc import IntegralMPC, closed_loop, closed_loop_poles

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

STEPS = 200


def tracking():
    """The notes' tracking example G(s) = 1/(s^2 + 0.4 s + 1), Ts = 0.5, Qy = 1, Rdu = 0.04."""
    model = rc.LinearSystem.from_transfer_function([1.0], [1.0, 0.4, 1.0], 0.5)
    return model, rc.Weights(y=1.0, du=0.04)


def afti16():
    model = rc.examples.afti16_plant()
    return model, rc.Weights(y=[100, 100], du=[1e-4, 1e-4]), rc.Constraints(u=(-25, 25))


def gain_mismatch(model, factor=1.2):
    return rc.LinearSystem(model.A, factor * model.B, model.C, dt=model.dt)


def final_offset(result, r):
    return float(np.abs(result.y[-1] - np.asarray(r)).max())


def steady_offset(ctrl, plant, r, d_u):
    """The exact steady-state error y - r of the unconstrained loop under r and an input bias d_u."""
    loop = closed_loop(ctrl, plant, disturbances=True)
    assert np.abs(np.linalg.eigvals(loop.A)).max() < 1.0  # stable, so the steady state is reached
    n_meas = loop.nu - ctrl.ny - ctrl.nu
    inputs = np.concatenate([r, np.zeros(n_meas), d_u])
    x_ss = np.linalg.solve(np.eye(loop.nx) - loop.A, loop.B @ inputs)
    return (loop.C @ x_ss + loop.D @ inputs)[: ctrl.ny] - np.asarray(r)


# -- tracking example: exact zero offset, with and without an observer ------------------------------------

@pytest.mark.parametrize("observer", ["kalman", None])
def test_tracking_mismatch_and_disturbance_zero_offset(observer):
    model, weights = tracking()
    plant = gain_mismatch(model)
    w = np.tile([0.05, -0.02], (STEPS, 1))  # constant, unmeasured
    ctrl = IntegralMPC(model, 10, weights=weights, integral_weight=0.1, observer=observer)
    result = rc.simulate(plant, ctrl, np.zeros(2), STEPS, r=[1.0], w=w)
    plain = rc.simulate(plant, rc.LinearMPC(model, 10, weights=weights), np.zeros(2), STEPS, r=[1.0], w=w)
    assert final_offset(result, [1.0]) < 1e-9
    assert final_offset(plain, [1.0]) > 1e-2  # about 0.09: the integral states are what removes it
    assert all(s is rc.Status.OPTIMAL for s in result.status)
    assert abs(ctrl.integral[0]) > 1e-2  # at rest, the integral holds what cancels the model error


def test_tracking_default_integral_weight_and_constraints():
    model, weights = tracking()
    ctrl = IntegralMPC(model, 10, weights=weights, constraints=rc.Constraints(u=(-1.5, 1.5)))
    assert_allclose(ctrl.Qi, [[0.1]])  # Qy / N
    result = rc.simulate(gain_mismatch(model, 0.8), ctrl, np.zeros(2), STEPS, r=[1.0])
    assert np.abs(result.u).max() <= 1.5 + 1e-9 and np.isclose(np.abs(result.u).max(), 1.5)  # it binds
    assert final_offset(result, [1.0]) < 1e-9


# -- AFTI-16 ---------------------------------------------------------------------------------------------------
# The closed loop keeps AFTI-16's phugoid nearly where it is (|z| = 0.99952 with N = 10: no controller of this
# horizon moves it), and the mismatch excites it, so the simulated error decays over thousands of steps. The
# exact steady state of the (stable) unconstrained loop shows that the offset it decays to is zero.

def test_afti16_mismatch_and_input_bias_zero_offset():
    model, weights, constraints = afti16()
    plant, r, bias = gain_mismatch(model), [0.0, 10.0], np.array([0.5, -0.5])
    w = np.tile(plant.B @ bias, (STEPS, 1))
    ctrl = IntegralMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints, integral_weight=10)
    result = rc.simulate(plant, ctrl, np.zeros(4), STEPS, r=r, w=w)
    plain_ctrl = rc.LinearMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints)
    plain = rc.simulate(plant, plain_ctrl, np.zeros(4), STEPS, r=r, w=w)
    assert np.abs(result.u).max() <= 25 + 1e-6 and np.abs(result.u[:10]).max() > 24.9  # saturated at first
    assert np.abs(result.u[-20:]).max() < 24.0  # ... and free at the end: the linear loop applies
    assert final_offset(result, r) < 1e-4
    assert final_offset(plain, r) > 1e-2
    assert np.abs(steady_offset(ctrl, plant, r, bias)).max() < 1e-9
    assert np.abs(steady_offset(plain_ctrl, plant, r, bias)).max() > 1e-2
    assert np.abs(closed_loop_poles(ctrl, plant)[0]) == pytest.approx(0.99952, abs=1e-5)  # the phugoid


def test_afti16_state_feedback_integral_without_mismatch():
    model, weights, constraints = afti16()
    r, bias = [0.0, 10.0], np.array([0.5, -0.5])
    ctrl = IntegralMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints, integral_weight=10,
                       observer=None)
    assert ctrl.measures_outputs is False
    result = rc.simulate(model, ctrl, np.zeros(4), STEPS, r=r, w=np.tile(model.B @ bias, (STEPS, 1)))
    assert final_offset(result, r) < 1e-6  # 2.7e-7: the phugoid's slow tail
    assert np.abs(steady_offset(ctrl, model, r, bias)).max() < 1e-9


# -- mechanics ------------------------------------------------------------------------------------------------

def test_hand_loop_matches_simulate_and_the_integral_is_the_sum_of_errors():
    model, weights = tracking()
    plant = gain_mismatch(model)
    a, b = IntegralMPC(model, 10, weights=weights), IntegralMPC(model, 10, weights=weights)
    result = rc.simulate(plant, a, np.zeros(2), 30, r=[1.0])
    x, u_prev, q = np.zeros(2), np.zeros(1), np.zeros(1)
    for t in range(30):
        y = plant.output(x)
        assert_allclose(b.integral, q, atol=1e-12)
        u = b(y, r=[1.0], u_prev=u_prev)
        assert_allclose(u, result.u[t], atol=1e-10)
        q = q + y - 1.0
        x, u_prev = plant.step(x, u), u
    assert_allclose(a.integral, b.integral, atol=1e-10)
    assert_allclose(a.integral, np.sum(result.y[:30] - 1.0, axis=0), atol=1e-10)


def test_prediction_integrates_the_predicted_error():
    model, weights = tracking()
    ctrl = IntegralMPC(model, 10, weights=weights, observer=None)
    ctrl(np.array([0.3, -0.1]), r=[1.0])
    sol = ctrl.solve(np.array([0.2, 0.1]), r=[1.0])
    X = sol.X  # [x; q] over the horizon
    assert X.shape == (11, 3)
    q0 = 0.3 * model.C[0, 0] - 0.1 * model.C[0, 1] - 1.0
    assert_allclose(X[0], [0.2, 0.1, q0], atol=1e-12)
    assert_allclose(X[1:, 2], X[:-1, 2] + X[:-1, :2] @ model.C[0] - 1.0, atol=1e-10)


def test_preview_reference_uses_its_first_row_for_the_integral():
    model, weights = tracking()
    ctrl = IntegralMPC(model, 10, weights=weights, observer=None)
    preview = np.linspace(0.5, 1.0, 4).reshape(-1, 1)
    sol = ctrl.solve(np.zeros(2), r=preview)
    held = IntegralMPC(model, 10, weights=weights, observer=None).solve(np.zeros(2), r=[0.5])
    assert sol.ok and not np.allclose(sol.u, held.u)  # the preview matters
    assert_allclose(ctrl.integral, [-0.5])  # q(1) = q(0) + y(0) - r(0), r(0) = first preview row


def test_measured_subset_integrates_only_those_outputs():
    model, weights, constraints = afti16()
    ctrl = IntegralMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints, measured=[1])
    assert ctrl.extended.nx == 5 and ctrl.extended.names["x"][-1] == "q_pitch"
    u_full = ctrl([0.3, 1.0], r=[0, 10])
    u_meas = ctrl.replace()([1.0], r=[0, 10])
    assert_allclose(u_full, u_meas)
    assert_allclose(ctrl.integral, [-9.0])


def test_measured_disturbance_flows_through():
    A = np.array([[0.8]])
    plant = rc.LinearSystem(A, [[1.0]], [[1.0]], dt=1.0, Bv=[[0.5]])
    ctrl = IntegralMPC(plant, 8, weights=rc.Weights(y=1.0, du=0.1), observer=None)
    result = rc.simulate(gain_mismatch_v(plant), ctrl, np.zeros(1), 150, r=[1.0], v=[2.0])
    assert final_offset(result, [1.0]) < 1e-9


def gain_mismatch_v(model):
    return rc.LinearSystem(model.A, 1.2 * model.B, model.C, dt=model.dt, Bv=model.Bv)


def test_given_observers_and_lqr_terminal_on_the_extended_model():
    model, weights = tracking()
    kf = SteadyStateKalmanFilter(model, np.eye(2), 1.0)
    lo = LuenbergerObserver(model, poles=[0.3, 0.4])
    plant = gain_mismatch(model)
    for observer in (kf, lo, KalmanFilter(model, np.eye(2), 1.0)):
        ctrl = IntegralMPC(model, 10, weights=weights.replace(u=1e-3, terminal="lqr"), observer=observer)
        assert ctrl.observer is observer
        assert final_offset(rc.simulate(plant, ctrl, np.zeros(2), STEPS, r=[1.0]), [1.0]) < 1e-8
    ext = ctrl.extended
    Qt = np.diag([0.0, 0.0, 0.1]) + ext.C.T @ ext.C
    P = rc.dare(ext.A, ext.B, Qt, np.array([[1e-3]])) - Qt
    assert_allclose(ctrl.mpc.P, P, atol=1e-8)


def test_interface_immutable_repr_replace_and_plant_sized_views():
    model, weights = tracking()
    ctrl = IntegralMPC(model, 10, weights=weights.replace(x=[0.1, 0.2]), constraints=rc.Constraints(x=(-5, 5)))
    assert (ctrl.nx, ctrl.nu, ctrl.ny, ctrl.nv, ctrl.horizon, ctrl.dt) == (2, 1, 1, 0, 10, 0.5)
    assert ctrl.measures_outputs is True and ctrl.estimate is None
    assert_allclose(ctrl.Qx, np.diag([0.1, 0.2]))  # (each its own statement: assert_allclose returns None)
    assert_allclose(ctrl.mpc.Qx, np.diag([0.1, 0.2, 0.1]))
    assert_allclose(ctrl.bounds["x"][1], [5, 5])
    assert ctrl.mpc.bounds["x"][1][2] == np.inf
    assert "IntegralMPC" in repr(ctrl) and "nq=1" in repr(ctrl)
    with pytest.raises(AttributeError):
        ctrl.horizon = 3
    ctrl([0.2], r=[1.0])
    other = ctrl.replace(horizon=7)
    assert other.horizon == 7 and ctrl.horizon == 10 and not other.integral.any() and ctrl.integral.any()
    assert ctrl.estimate is not None and other.estimate is None


# -- bad input ------------------------------------------------------------------------------------------------

def _zero_at_one():
    # x+ = A x + B u, y = C x with the zero of (z - 1) / ((z - 0.5)(z - 0.6)): no constant input holds y != 0
    return rc.LinearSystem([[1.1, -0.3], [1.0, 0.0]], [[1.0], [0.0]], [[1.0, -1.0]], dt=1.0)


BAD = {
    "integral weight size": (dict(integral_weight=[1.0, 2.0]), DimensionError),
    "integral weight zero": (dict(integral_weight=0.0), InvalidParameterError),
    "observer name": (dict(observer="luenberger"), InvalidParameterError),
    "observer type": (dict(observer=np.eye(2)), InvalidParameterError),
    "noise without kalman": (dict(observer=None, noise=(np.eye(2), 1.0)), InvalidParameterError),
    "noise not a pair": (dict(noise=np.eye(2)), InvalidParameterError),
    "mpi terminal set": (dict(constraints=rc.Constraints(u=1, terminal_set="mpi")), InvalidParameterError),
    "lqr without Ru": (dict(weights=rc.Weights(y=1, du=0.1, terminal="lqr")), InvalidParameterError),
    "measured out of range": (dict(measured=[1]), InvalidParameterError),
    "unknown keyword": (dict(Hp=3), UnknownParameterError),
    "observer sizes": (dict(observer=SteadyStateKalmanFilter(
        rc.LinearSystem(np.eye(3) * 0.5, np.ones((3, 1)), np.ones((1, 3)), dt=0.5), np.eye(3), 1.0)), DimensionError),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_construction_raises(case):
    model, weights = tracking()
    kwargs, error = BAD[case]
    with pytest.raises(error) as info:
        IntegralMPC(model, 10, **{"weights": weights, **kwargs})
    assert isinstance(info.value, RecedeError)


def test_no_integral_action_possible_or_weighted():
    with pytest.raises(InvalidParameterError, match="transmission zero at z = 1"):
        IntegralMPC(_zero_at_one(), 5, weights=rc.Weights(y=1.0, du=0.1))
    model, _ = tracking()
    with pytest.raises(InvalidParameterError, match="integral_weight"):
        IntegralMPC(model, 5, weights=rc.Weights(du=0.1))
    afti, weights, _ = afti16()
    observer = SteadyStateKalmanFilter(afti, np.eye(4), 1.0, measured=[0])
    with pytest.raises(InvalidParameterError, match="same measured"):
        IntegralMPC(afti, 5, weights=weights, observer=observer)


def test_bad_calls_raise_and_leave_the_integral():
    model, weights = tracking()
    ctrl = IntegralMPC(model, 10, weights=weights)
    with pytest.raises(UnknownParameterError):
        ctrl.solve([0.0], ref=1.0)
    with pytest.raises(DimensionError):
        ctrl.solve([0.0, 1.0, 2.0])
    with pytest.raises(DimensionError):
        ctrl.solve([0.0], r=[1.0, 2.0])
    with pytest.raises(InvalidParameterError):
        ctrl.solve([0.0], r=[np.nan])
    with pytest.raises(InvalidParameterError):
        ctrl.solve([0.0], v=[1.0])
    assert not ctrl.integral.any() and ctrl.estimate is None


def test_integral_mpc_pickles_as_its_arguments():
    import pickle

    plant = rc.examples.afti16().plant
    ctrl = rc.IntegralMPC(plant, 5, weights=rc.Weights(y=[1.0, 1.0], du=[0.1, 0.1]))
    again = pickle.loads(pickle.dumps(ctrl))
    y = np.array([0.1, -0.2])
    np.testing.assert_allclose(again.solve(y, r=[0.0, 1.0]).u, ctrl.solve(y, r=[0.0, 1.0]).u, atol=1e-12)
