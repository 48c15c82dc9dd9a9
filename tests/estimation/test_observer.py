"""LuenbergerObserver: placed poles, a given gain, convergence, a singular A."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import recede as rc
from recede.errors import InvalidParameterError
from recede.estimation import LuenbergerObserver, SteadyStateKalmanFilter
from support.estimation_cases import A, B, C, Q, R, plant


def test_luenberger_places_requested_poles():
    poles = [0.1, 0.2, 0.3]
    obs = LuenbergerObserver(plant(), poles=poles)
    assert_allclose(np.sort(np.linalg.eigvals(A - obs.L @ C).real), poles, atol=1e-8)
    assert_allclose(np.sort(np.linalg.eigvals(A - A @ obs.M @ C).real), poles, atol=1e-8)
    assert_allclose(np.sort(obs.poles.real), poles, atol=1e-8)
    complex_poles = [0.5, 0.3 + 0.2j, 0.3 - 0.2j]
    single = LuenbergerObserver(plant(), poles=complex_poles, measured=[0])
    got = np.linalg.eigvals(A - single.L @ C[:1])
    assert_allclose(np.sort_complex(got), np.sort_complex(np.array(complex_poles)), atol=1e-8)


def test_luenberger_with_singular_A():
    A0 = np.diag([0.0, 0.5])
    sys = rc.LinearSystem(A0, [[1.0], [1.0]], [[1.0, 1.0]], dt=1.0)
    obs = LuenbergerObserver(sys, poles=[0.0, 0.2])
    assert_allclose(obs.L, A0 @ obs.M, atol=1e-12)
    assert_allclose(np.sort(obs.poles.real), [0.0, 0.2], atol=1e-8)
    with pytest.raises(InvalidParameterError, match="singular"):
        LuenbergerObserver(sys, poles=[0.1, 0.2])


def test_luenberger_estimate_converges_to_true_state():
    obs = LuenbergerObserver(plant(), poles=[0.0, 0.1, 0.2])
    x, state = np.array([1.0, -2.0, 0.5]), obs.initial_state()
    for k in range(40):
        u = np.array([np.cos(k)])
        _, state = obs.step(state, C @ x, u)
        x = A @ x + B @ u
    assert np.max(np.abs(x - state.x)) < 1e-8


def test_luenberger_given_gain():
    M = SteadyStateKalmanFilter(plant(), Q, R).M
    obs = LuenbergerObserver(plant(), gain=M)
    assert_allclose(obs.M, M)
    assert obs.initial_state().P is None
    with pytest.raises(InvalidParameterError, match="unstable"):
        LuenbergerObserver(plant(), gain=np.zeros((3, 2)) - 5.0)


def test_observers_and_filters_pickle_and_estimate_alike():
    """The immutability guard must not block unpickling (monte_carlo ships observers to workers)."""
    import pickle

    from recede.estimation import KalmanFilter

    observers = [LuenbergerObserver(plant(), poles=[0.1, 0.2, 0.3]), SteadyStateKalmanFilter(plant(), Q, R),
                 KalmanFilter(plant(), Q, R, P0=np.eye(3))]
    y, u = np.array([0.3, -0.1]), np.array([0.2])
    for obs in observers:
        clone = pickle.loads(pickle.dumps(obs))
        assert type(clone) is type(obs)
        a = obs.update(obs.initial_state(), y[: C.shape[0]], u)
        b = clone.update(clone.initial_state(), y[: C.shape[0]], u)
        assert_allclose(b.x, a.x, atol=0)
        with pytest.raises(AttributeError, match="immutable"):
            clone.system = None


# -- survivors of the mutation run (docs/testing.md) ---------------------------------------------------------
def test_states_and_observers_summarise_themselves():
    from recede.estimation import EstimatorState, KalmanFilter, LuenbergerObserver, SteadyStateKalmanFilter
    assert repr(EstimatorState(np.array([1.0, 2.123456]))) == "EstimatorState(nx=2, x=[1.     2.1235], P=None)"
    assert repr(EstimatorState(np.zeros(3), np.eye(3))) == "EstimatorState(nx=3, x=[0. 0. 0.], P=<(3, 3)>)"
    s = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], [[1.0, 0.0]], dt=1.0)
    assert repr(KalmanFilter(s, 0.1, 0.2)) == "KalmanFilter(nx=2, nu=1, measured=(0,), time-varying)"
    assert repr(SteadyStateKalmanFilter(s, 0.1, 0.2)) == \
        "SteadyStateKalmanFilter(nx=2, nu=1, measured=(0,), steady-state gain)"
    assert repr(LuenbergerObserver(s, poles=[0.5, 0.4])) == "LuenbergerObserver(nx=2, nu=1, measured=(0,))"
