"""Sampled-data MRAC and L1 in simulate and monte_carlo, against the designs' own continuous simulations."""

import pickle

import numpy as np
import pytest

import recede as rc
from recede.control import MRAC, L1AdaptiveController, StateFeedbackMRAC
from recede.sim import SampledController

A, B, AM, BM = 1.0, 0.5, 2.0, 2.0  # dy/dt = -y + 0.5 u; model dy_m/dt = -2 y_m + 2 u_c: ideal gains (4, 2)
AM2 = np.array([[0.0, 1.0], [-1.0, -1.4]])
B2 = np.array([0.0, 1.0])
THETA = np.array([2.0, -1.0])


def square(t):
    return 1.0 if (t // 10.0) % 2 == 0 else -1.0


def mrac_plant(dt):
    return rc.LinearSystem.from_continuous([[-A]], [[B]], [[1.0]], dt=dt)


def test_sampled_mrac_converges_to_the_continuous_loop_at_first_order_and_reaches_the_ideal_gains():
    design = MRAC(AM, BM, gamma=2.0)
    gaps = []
    for dt in (0.02, 0.01):
        ctrl = SampledController(design, dt)
        sim = rc.simulate(mrac_plant(dt), ctrl, [0.0], int(round(40.0 / dt)), r=square)
        cont = design.simulate(A, B, square, 40.0, dt=dt)
        gaps.append((np.max(np.abs(sim.x[:, 0] - cont.x[:, 0])), np.max(np.abs(ctrl.state[1:3] - cont.theta[-1]))))
    # holding u and y over a sample is a first-order error: halving dt halves the gap (measured 0.012 -> 0.006)
    assert gaps[1][0] < 0.01 and gaps[1][1] < 0.03
    for coarse, fine in zip(*gaps):
        assert 1.8 < coarse / fine < 2.2
    long = SampledController(MRAC(AM, BM, gamma=5.0), 0.02)
    rc.simulate(mrac_plant(0.02), long, [0.0], 5000, r=square)  # 100 s
    np.testing.assert_allclose(long.state[1:3], design.ideal_parameters(A, B), atol=0.1)


@pytest.mark.parametrize("design", [
    L1AdaptiveController(AM2, B2, adaptation_rate=1e3, bandwidth=20.0, theta_bound=5.0),
    StateFeedbackMRAC(AM2, B2, adaptation_rate=50.0, theta_bound=5.0),
], ids=["L1", "state-feedback MRAC"])
def test_sampled_state_feedback_designs_track_like_their_continuous_loops(design):
    dt = 1e-3
    plant = rc.LinearSystem.from_continuous(AM2 + np.outer(B2, THETA), B2[:, None], [[1.0, 0.0]], dt=dt)
    sim = rc.simulate(plant, SampledController(design, dt, substeps=1), [0.0, 0.0], 3000, r=1.0)
    cont = design.simulate(THETA, 1.0, 3.0, dt=dt)
    assert np.max(np.abs(sim.x - cont.x)) < 0.02
    assert abs(sim.y[-1, 0] - 1.0) < 0.05  # tracks the unit step despite the unknown theta


def test_monte_carlo_restores_the_controller_state_per_run_and_pickles():
    dt = 0.01
    ctrl = SampledController(MRAC(AM, BM, gamma=2.0), dt)
    plant = mrac_plant(dt)
    x0s = np.array([[0.0], [0.5], [0.0]])
    mc = rc.monte_carlo(plant, ctrl, x0s, steps=300, r=1.0, keep="all")
    # runs 0 and 2 start alike and see no disturbance: the restored state makes them equal
    np.testing.assert_array_equal(mc.x[0], mc.x[2])
    alone = rc.simulate(plant, ctrl.replace(), [0.5], 300, r=1.0)
    np.testing.assert_allclose(mc.x[1], alone.x, atol=1e-12)
    clone = pickle.loads(pickle.dumps(ctrl))
    assert isinstance(clone, SampledController) and clone.state is None and clone.dt == dt
    assert pickle.loads(pickle.dumps(ctrl.design)).rule == "lyapunov"


def test_bad_input_names_the_argument():
    with pytest.raises(rc.errors.InvalidParameterError, match="design of SampledController"):
        SampledController(rc.dlqr, 0.1)
    with pytest.raises(rc.errors.InvalidParameterError, match="dt"):
        SampledController(MRAC(AM, BM, 1.0), 0.0)
    with pytest.raises(rc.errors.DimensionError, match="theta0"):
        SampledController(MRAC(AM, BM, 1.0), 0.1, theta0=[1.0, 2.0, 3.0])
    with pytest.raises(rc.errors.DimensionError, match="scalar command"):
        SampledController(MRAC(AM, BM, 1.0), 0.1).solve([0.0], r=[1.0, 2.0])


def test_on_the_controller_base_frozen_reset_and_protocol():
    ctrl = SampledController(MRAC(AM, BM, gamma=2.0), 0.01)
    with pytest.raises(AttributeError):
        ctrl.dt = 0.1
    twin = ctrl.replace()
    for t in range(5):  # solve and __call__ advance the ODE state alike
        np.testing.assert_array_equal(ctrl([0.1 * t], r=1.0), twin.solve([0.1 * t], r=1.0).u)
    np.testing.assert_array_equal(ctrl.state, twin.state)
    moved = ctrl.state
    ctrl.reset()  # back to the construction state: the next solve starts from initial_state(x)
    assert ctrl.state is None
    fresh = SampledController(MRAC(AM, BM, gamma=2.0), 0.01)
    np.testing.assert_array_equal(ctrl([0.3], r=1.0), fresh([0.3], r=1.0))
    assert not np.array_equal(ctrl.state, moved)
    assert ctrl.cost_terms() is None and ctrl.constraint_specs() == () and ctrl.signals.dt == 0.01
    assert repr(ctrl).startswith("SampledController(") and "substeps=4" in repr(ctrl)
    with pytest.raises(rc.errors.UnknownParameterError, match="substep"):
        ctrl.replace(substep=2)
