"""OffsetFreeMPC: zero steady-state offset under disturbances and model mismatch, the estimate, validation."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, RecedeError, UnknownParameterError
from recede.estimation import DisturbanceModel, input_disturbance_model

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


# -- tracking example: exact zero offset ----------------------------------------------------------------

def test_tracking_gain_mismatch_zero_offset_and_plain_mpc_keeps_one():
    model, weights = tracking()
    plant = gain_mismatch(model)
    offset_free = rc.simulate(plant, rc.OffsetFreeMPC(model, 10, weights=weights), np.zeros(2), STEPS, r=[1.0])
    plain = rc.simulate(plant, rc.LinearMPC(model, 10, weights=weights), np.zeros(2), STEPS, r=[1.0])
    assert final_offset(offset_free, [1.0]) < 1e-6
    assert final_offset(plain, [1.0]) > 1e-2  # about 0.074: the scheme is what removes it
    assert all(s is rc.Status.OPTIMAL for s in offset_free.status)


def test_tracking_constant_state_disturbance_zero_offset():
    model, weights = tracking()
    w = np.tile([0.05, -0.02], (STEPS, 1))
    offset_free = rc.simulate(model, rc.OffsetFreeMPC(model, 10, weights=weights), np.zeros(2), STEPS, r=[1.0], w=w)
    plain = rc.simulate(model, rc.LinearMPC(model, 10, weights=weights), np.zeros(2), STEPS, r=[1.0], w=w)
    assert final_offset(offset_free, [1.0]) < 1e-6
    assert final_offset(plain, [1.0]) > 1e-3  # about 0.015


# -- AFTI-16 ---------------------------------------------------------------------------------------------
# AFTI-16's phugoid (continuous poles -0.0075 +- 0.0556j, |z| = 0.99963 per 0.05 s step, a time constant
# of about 130 s) is barely observable from attack and pitch, so the estimation error along it decays over
# thousands of steps: after 200 steps (10 s) with output integrators a residual of ~2e-4 remains (shrinking
# with run length), three orders of magnitude below plain LinearMPC's 0.16. A state disturbance that enters
# like an input bias is matched exactly by input integrators, and then the offset is gone to ~1e-8.

def test_afti16_gain_mismatch_offset_removed():
    model, weights, constraints = afti16()
    plant, r = gain_mismatch(model), [0.0, 10.0]
    ctrl = rc.OffsetFreeMPC(model, 10, weights=weights, constraints=constraints)
    short = rc.simulate(plant, ctrl, np.zeros(4), STEPS, r=r)
    longer = rc.simulate(plant, ctrl.replace(), np.zeros(4), 2 * STEPS, r=r)
    plain = rc.simulate(plant, rc.LinearMPC(model, 10, weights=weights, constraints=constraints),
                        np.zeros(4), STEPS, r=r)
    assert final_offset(plain, r) > 0.1
    assert final_offset(short, r) < 5e-4
    assert final_offset(longer, r) < 0.5 * final_offset(short, r)  # still converging, towards zero
    assert np.abs(short.u).max() <= 25 + 1e-6


def test_afti16_input_bias_disturbance_zero_offset():
    model, weights, constraints = afti16()
    r = [0.0, 10.0]
    w = np.tile(model.B @ [0.5, -0.5], (STEPS, 1))
    ctrl = rc.OffsetFreeMPC(model, 10, weights=weights, constraints=constraints,
                            disturbance=input_disturbance_model(model))
    result = rc.simulate(model, ctrl, np.zeros(4), STEPS, r=r, w=w)
    plain = rc.simulate(model, rc.LinearMPC(model, 10, weights=weights, constraints=constraints),
                        np.zeros(4), STEPS, r=r, w=w)
    assert final_offset(result, r) < 1e-6
    assert final_offset(plain, r) > 5e-3
    assert_allclose(ctrl.estimate[4:], [0.5, -0.5], atol=1e-4)  # the bias, identified


# -- both at once: a 20 % gain error and a constant unmeasured disturbance ---------------------------------

def steady_offset(ctrl, plant, r, d_u):
    """The exact steady-state error y - r of the unconstrained loop under r and an input bias d_u."""
    loop = rc.mpc.closed_loop(ctrl, plant, disturbances=True)
    assert np.abs(np.linalg.eigvals(loop.A)).max() < 1.0  # stable: the steady state is where it goes
    inputs = np.concatenate([r, np.zeros(loop.nu - ctrl.ny - ctrl.nu), d_u])
    x_ss = np.linalg.solve(np.eye(loop.nx) - loop.A, loop.B @ inputs)
    return (loop.C @ x_ss + loop.D @ inputs)[: ctrl.ny] - np.asarray(r)


def test_tracking_mismatch_and_disturbance_together_zero_offset():
    model, weights = tracking()
    plant = gain_mismatch(model)
    w = np.tile(plant.B[:, 0] * 0.2, (STEPS, 1))  # an input bias of 0.2 on the stronger plant
    ctrl = rc.OffsetFreeMPC(model, 10, weights=weights, constraints=rc.Constraints(u=(-3, 3)))
    result = rc.simulate(plant, ctrl, np.zeros(2), STEPS, r=[1.0], w=w)
    plain = rc.LinearMPC(model, 10, weights=weights, constraints=rc.Constraints(u=(-3, 3)))
    assert final_offset(result, [1.0]) < 1e-6
    assert final_offset(rc.simulate(plant, plain, np.zeros(2), STEPS, r=[1.0], w=w), [1.0]) > 1e-2
    assert abs(steady_offset(ctrl, plant, [1.0], [0.2])[0]) < 1e-12
    assert abs(steady_offset(plain, plant, [1.0], [0.2])[0]) > 1e-2


@pytest.mark.parametrize("disturbance", ["output", "input"])
def test_afti16_mismatch_and_input_bias_together(disturbance):
    # The exact steady state of the (stable) unconstrained loop has zero offset; the simulation gets there
    # slowly. With output integrators the observer confuses the output disturbances with the phugoid (a pole
    # pair at |z| = 0.99958): 1.5e-2 left after 200 steps, 7e-4 after 600. Input integrators match both the
    # bias and the gain error (u_true = 1.2 u is u + 0.2 u) and leave the phugoid's tail, 8e-4 at 200 steps.
    model, weights, constraints = afti16()
    steps = 600 if disturbance == "output" else STEPS
    plant, r, bias = gain_mismatch(model), [0.0, 10.0], np.array([0.5, -0.5])
    w = np.tile(plant.B @ bias, (steps, 1))
    model_d = None if disturbance == "output" else input_disturbance_model(model)
    # the notes' Nu = 3 (with Nu = N the unconstrained plain MPC is unstable on the stronger plant)
    ctrl = rc.OffsetFreeMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints,
                            disturbance=model_d)
    result = rc.simulate(plant, ctrl, np.zeros(4), steps, r=r, w=w)
    plain = rc.LinearMPC(model, 10, control_horizon=3, weights=weights, constraints=constraints)
    assert np.abs(result.u[:5]).max() > 24.9 and np.abs(result.u[-20:]).max() < 24.0  # bound, then free
    error = np.abs(result.y - r).max(axis=1)
    assert error[-1] < 1e-3 and error[-1] < error[steps // 3]  # on its way to ...
    assert np.abs(steady_offset(ctrl, plant, r, bias)).max() < 1e-9  # ... exactly zero
    assert final_offset(rc.simulate(plant, plain, np.zeros(4), steps, r=r, w=w), r) > 1e-2
    assert np.abs(steady_offset(plain, plant, r, bias)).max() > 1e-2


# -- the estimate ------------------------------------------------------------------------------------------

def test_estimate_converges_to_true_state_and_disturbance():
    model, weights = tracking()
    d0 = 0.3  # an input bias: x+ = A x + B (u + d0), which the input integrator model matches exactly
    ctrl = rc.OffsetFreeMPC(model, 10, weights=weights, disturbance=input_disturbance_model(model))
    assert ctrl.estimate is None
    result = rc.simulate(model, ctrl, np.zeros(2), STEPS, r=[1.0], w=np.tile(model.B[:, 0] * d0, (STEPS, 1)))
    assert_allclose(ctrl.estimate, np.concatenate([result.x[-2], [d0]]), atol=1e-6)


def test_output_disturbance_estimate_explains_the_output():
    model, weights = tracking()
    ctrl = rc.OffsetFreeMPC(model, 10, weights=weights)
    plant = gain_mismatch(model)
    result = rc.simulate(plant, ctrl, np.zeros(2), STEPS, r=[1.0])
    assert ctrl.augmented.nx == 3 and ctrl.disturbance.nd == 1
    assert_allclose(ctrl.augmented.C @ ctrl.estimate, result.y[-2], atol=1e-8)  # innovation -> 0
    assert abs(ctrl.estimate[2]) > 1e-2  # the disturbance estimate carries the mismatch


def test_hand_loop_matches_simulate_and_time_update_uses_u_prev():
    model, weights = tracking()
    plant = gain_mismatch(model)
    a, b = rc.OffsetFreeMPC(model, 10, weights=weights), rc.OffsetFreeMPC(model, 10, weights=weights)
    result = rc.simulate(plant, a, np.zeros(2), 30, r=[1.0])
    x, u_prev = np.zeros(2), np.zeros(1)
    for t in range(30):
        u = b(plant.output(x), r=[1.0], u_prev=u_prev)
        assert_allclose(u, result.u[t], atol=1e-10)
        x, u_prev = plant.step(x, u), u
    assert_allclose(a.estimate, b.estimate, atol=1e-10)


# -- design options --------------------------------------------------------------------------------------

def test_state_weights_bounds_and_lqr_terminal_are_padded():
    model, weights = tracking()
    ctrl = rc.OffsetFreeMPC(model, 5, weights=weights.replace(x=[0.1, 0.2], u=0.01, terminal="lqr"),
                            constraints=rc.Constraints(x=(-5, 5), u=(-2, 2)))
    assert_allclose(ctrl.mpc.Qx, np.diag([0.1, 0.2, 0.0]))
    assert_allclose(ctrl.Qx, np.diag([0.1, 0.2]))  # what simulate's metrics see: the plant's sizes
    lo, hi = ctrl.mpc.bounds["x"]
    assert_allclose(lo, [-5, -5, -np.inf])  # (each its own statement: assert_allclose returns None)
    assert_allclose(hi, [5, 5, np.inf])
    lo, hi = ctrl.bounds["x"]
    assert_allclose(lo, [-5, -5])
    assert_allclose(hi, [5, 5])
    Qt = np.diag([0.1, 0.2]) + model.C.T @ model.C
    P = rc.dare(model.A, model.B, Qt, np.array([[0.01]])) - Qt
    assert_allclose(ctrl.mpc.P[:2, :2], P, atol=1e-8)
    assert not ctrl.mpc.P[2:].any()
    assert ctrl.solve([0.5], r=[1.0]).ok


def test_interface_immutable_repr_and_replace():
    model, weights = tracking()
    ctrl = rc.OffsetFreeMPC(model, 10, weights=weights)
    assert (ctrl.nx, ctrl.nu, ctrl.ny, ctrl.nv, ctrl.horizon, ctrl.dt) == (2, 1, 1, 0, 10, 0.5)
    assert ctrl.measures_outputs is True
    assert_allclose(ctrl.Qy, [[1.0]])
    assert_allclose(ctrl.Rdu, [[0.04]])
    assert "OffsetFreeMPC" in repr(ctrl) and "nxd=1" in repr(ctrl)
    with pytest.raises(AttributeError):
        ctrl.horizon = 3
    with pytest.raises(AttributeError):
        ctrl.not_an_attribute = 1
    ctrl(np.array([0.2]), r=[1.0])
    other = ctrl.replace(horizon=7)
    assert other.horizon == 7 and ctrl.horizon == 10 and other.estimate is None and ctrl.estimate is not None
    sol = ctrl.solve([0.2], r=[1.0], u_prev=[0.1])
    assert isinstance(sol, rc.Solution) and sol.X.shape == (11, 3)


def test_full_output_vector_accepted_with_measured_subset():
    model, weights, constraints = afti16()
    ctrl = rc.OffsetFreeMPC(model, 5, weights=weights, constraints=constraints, measured=[1],
                            disturbance=DisturbanceModel(np.zeros((4, 1)), [[0.0], [1.0]]))
    u_full = ctrl([0.3, 1.0], r=[0, 10])
    u_meas = ctrl.replace()([1.0], r=[0, 10])
    assert_allclose(u_full, u_meas)


# -- bad input ------------------------------------------------------------------------------------------------

BAD = {
    "disturbance size": (lambda m: dict(disturbance=DisturbanceModel(np.zeros((3, 1)), [[1.0]])), DimensionError),
    "disturbance type": (lambda m: dict(disturbance="output"), InvalidParameterError),
    "noise not a pair": (lambda m: dict(noise=np.eye(3)), InvalidParameterError),
    "noise Q size": (lambda m: dict(noise=(np.eye(2), 1.0)), DimensionError),
    "unknown keyword": (lambda m: dict(Hp=3), UnknownParameterError),
    "mpi terminal set": (lambda m: dict(constraints=rc.Constraints(u=1, terminal_set="mpi")), InvalidParameterError),
    "lqr without Ru": (lambda m: dict(weights=rc.Weights(y=1, du=0.1, terminal="lqr")), InvalidParameterError),
    "too many integrators": (lambda m: dict(disturbance=DisturbanceModel(np.zeros((2, 2)), [[1.0, 1.0]])),
                             InvalidParameterError),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_construction_raises(case):
    model, weights = tracking()
    make, error = BAD[case]
    kwargs = {"weights": weights, **make(model)}
    with pytest.raises(error) as info:
        rc.OffsetFreeMPC(model, 10, **kwargs)
    assert isinstance(info.value, RecedeError)


def test_bad_calls_raise_and_leave_the_estimate():
    model, weights = tracking()
    ctrl = rc.OffsetFreeMPC(model, 10, weights=weights)
    with pytest.raises(UnknownParameterError):
        ctrl.solve([0.0], ref=1.0)
    with pytest.raises(UnknownParameterError):
        ctrl([0.0], ref=1.0)
    with pytest.raises(DimensionError):
        ctrl.solve([0.0, 1.0, 2.0])
    with pytest.raises(DimensionError):
        ctrl.solve([0.0], r=[1.0, 2.0])
    assert ctrl.estimate is None  # nothing committed by failed calls
