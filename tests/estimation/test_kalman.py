"""KalmanFilter, SteadyStateKalmanFilter and LuenbergerObserver against independent computations."""

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, RecedeError, UnknownParameterError
from recede.estimation import EstimatorState, KalmanFilter, LuenbergerObserver, SteadyStateKalmanFilter

from support.estimation_cases import A, B, C, Q, R, plant

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def reference_recursion(P0, steps, A=A, C=C, Q=Q, R=R):
    """Covariance recursion written out independently: Joseph update, then P+ = A P A' + Q."""
    priors, gains, posts = [P0], [], []
    P = P0
    n = A.shape[0]
    for _ in range(steps):
        S = C @ P @ C.T + R
        M = P @ C.T @ np.linalg.inv(S)
        I_MC = np.eye(n) - M @ C
        P_post = I_MC @ P @ I_MC.T + M @ R @ M.T
        P = A @ P_post @ A.T + Q
        gains.append(M)
        posts.append(P_post)
        priors.append(P)
    return priors, gains, posts


def test_time_varying_covariance_matches_independent_recursion():
    P0 = 2.0 * np.eye(3)
    kf = KalmanFilter(plant(), Q, R, P0=P0)
    priors, gains, posts = reference_recursion(P0, 25)
    state = kf.initial_state()
    assert_allclose(state.P, P0)
    rng = np.random.default_rng(0)
    for k in range(25):
        assert_allclose(kf.innovation_gain(state), gains[k], rtol=1e-10, atol=1e-12)
        filtered = kf.update(state, rng.normal(size=2))
        assert_allclose(filtered.P, posts[k], rtol=1e-10, atol=1e-12)
        state = kf.predict(filtered, [0.3])
        assert_allclose(state.P, priors[k + 1], rtol=1e-10, atol=1e-12)


def test_state_recursion_is_the_notes_form():
    kf = KalmanFilter(plant(), Q, R, x0=[0.5, -0.2, 0.1], P0=np.eye(3))
    state = kf.initial_state()
    y, u = np.array([0.4, 0.3]), np.array([1.5])
    M = kf.innovation_gain(state)
    x_filt_expected = state.x + M @ (y - C @ state.x)
    x_filt, nxt = kf.step(state, y, u)
    assert_allclose(x_filt, x_filt_expected)
    assert_allclose(nxt.x, A @ x_filt_expected + B @ u)


def test_converges_to_steady_state_gain_from_scipy_dare():
    kf = KalmanFilter(plant(), Q, R, P0=10 * np.eye(3))
    ss = SteadyStateKalmanFilter(plant(), Q, R)
    P_dare = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
    M_dare = P_dare @ C.T @ np.linalg.inv(C @ P_dare @ C.T + R)
    assert_allclose(ss.P, P_dare, rtol=1e-9, atol=1e-12)
    assert_allclose(ss.M, M_dare, rtol=1e-9, atol=1e-12)
    assert_allclose(ss.L, A @ M_dare, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(np.linalg.eigvals(A - ss.L @ C))) < 1
    state = kf.initial_state()
    for _ in range(400):
        state = kf.predict(kf.update(state, [0.0, 0.0]), [0.0])
    assert_allclose(state.P, P_dare, rtol=1e-7, atol=1e-10)
    assert_allclose(kf.innovation_gain(state), ss.M, rtol=1e-7, atol=1e-10)


def test_steady_state_filter_predictor_form_equals_update_then_predict():
    ss = SteadyStateKalmanFilter(plant(), Q, R, x0=[1.0, 0.0, -1.0])
    state = ss.initial_state()
    y, u = np.array([0.2, -0.1]), np.array([0.7])
    _, nxt = ss.step(state, y, u)
    assert_allclose(nxt.x, A @ state.x + B @ u + ss.L @ (y - C @ state.x))
    assert_allclose(nxt.P, ss.P)
    assert_allclose(ss.update(state, y).P, ss.P_filtered)


def test_monte_carlo_error_covariance_matches_P():
    rng = np.random.default_rng(12345)
    P0 = 0.5 * np.eye(3)
    x0_hat = np.array([1.0, -1.0, 0.5])
    kf = KalmanFilter(plant(), Q, R, x0=x0_hat, P0=P0)
    runs, steps = 600, 12
    errors_filtered, errors_prior = [], []
    cq, cr, cp = np.linalg.cholesky(Q), np.linalg.cholesky(R), np.linalg.cholesky(P0)
    for _ in range(runs):
        x = x0_hat + cp @ rng.normal(size=3)
        state = kf.initial_state()
        for k in range(steps):
            u = np.array([np.sin(0.3 * k)])
            y = C @ x + cr @ rng.normal(size=2)
            x_filt, state = kf.step(state, y, u)
            if k == steps - 1:
                errors_filtered.append(x - x_filt)
            x = A @ x + B @ u + cq @ rng.normal(size=3)
        errors_prior.append(x - state.x)
    ref = kf.initial_state()
    for k in range(steps):
        filt = kf.update(ref, [0.0, 0.0])
        ref = kf.predict(filt, [0.0])
    for errs, P in ((np.array(errors_filtered), filt.P), (np.array(errors_prior), ref.P)):
        assert np.all(np.abs(errs.mean(axis=0)) < 4 * np.sqrt(np.diag(P) / runs))
        cov = np.cov(errs.T)
        assert_allclose(np.diag(cov), np.diag(P), rtol=0.2)
        assert np.max(np.abs(cov - P)) < 0.2 * np.max(np.diag(P))


def test_measured_subset_uses_only_those_rows():
    kf = KalmanFilter(plant(), Q, R[1:, 1:], measured=[1], P0=np.eye(3))
    state = kf.initial_state()
    full = kf.update(state, [99.0, 0.4])          # the unmeasured y1 is ignored
    only = kf.update(state, [0.4])
    assert_allclose(full.x, only.x)
    M = np.eye(3) @ C[1:].T / (C[1:] @ C[1:].T + R[1, 1])
    assert_allclose(only.x, M[:, 0] * 0.4)
    assert kf.C_m.shape == (1, 3)


def test_feedthrough_and_measured_disturbance():
    sys = rc.LinearSystem(A, B, C, [[0.5], [0.0]], dt=0.1, Bv=[[0.1], [0.0], [0.0]], Dv=[[0.0], [1.0]])
    kf = KalmanFilter(sys, Q, R, P0=np.eye(3))
    state = kf.initial_state()
    with pytest.raises(InvalidParameterError, match="needs u"):
        kf.update(state, [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="needs v"):
        kf.update(state, [0.0, 0.0], u=[1.0])
    with pytest.raises(InvalidParameterError, match="needs v"):
        kf.predict(state, [1.0])
    filt = kf.update(state, [0.5, 2.0], u=[1.0], v=[2.0])
    assert_allclose(filt.x, state.x)                # y equals its prediction: no correction
    assert_allclose(kf.predict(filt, [1.0], v=[2.0]).x, B[:, 0] + np.array([0.2, 0.0, 0.0]))


def test_objects_are_frozen_and_repr_shows_dimensions():
    kf = KalmanFilter(plant(), Q, R)
    with pytest.raises(AttributeError):
        kf.Q = np.eye(3)
    with pytest.raises(ValueError):
        kf.Q[0, 0] = 1.0
    state = kf.initial_state()
    with pytest.raises(AttributeError):
        state.x = np.zeros(3)
    with pytest.raises(ValueError):
        state.x[0] = 1.0
    assert "nx=3" in repr(kf) and "measured=(0, 1)" in repr(kf)
    assert "nx=3" in repr(SteadyStateKalmanFilter(plant(), Q, R))
    assert "nx=3" in repr(state)


def test_undetectable_plant_is_rejected_by_steady_state_filter():
    sys = rc.LinearSystem(np.diag([1.0, 0.5]), np.ones((2, 1)), [[0.0, 1.0]], dt=1.0)
    with pytest.raises(InvalidParameterError, match="z = 1"):
        SteadyStateKalmanFilter(sys, np.eye(2), 1.0)


BAD_INPUTS = {
    "Q wrong shape": (lambda: KalmanFilter(plant(), np.eye(2), R), DimensionError),
    "Q not PSD": (lambda: KalmanFilter(plant(), -np.eye(3), R), InvalidParameterError),
    "Q not symmetric": (lambda: KalmanFilter(plant(), [[1, 1, 0], [0, 1, 0], [0, 0, 1]], R), InvalidParameterError),
    "R not PD": (lambda: KalmanFilter(plant(), Q, np.diag([1.0, 0.0])), InvalidParameterError),
    "R wrong size for measured": (lambda: KalmanFilter(plant(), Q, R, measured=[0]), DimensionError),
    "P0 not PSD": (lambda: KalmanFilter(plant(), Q, R, P0=-np.eye(3)), InvalidParameterError),
    "x0 wrong size": (lambda: KalmanFilter(plant(), Q, R, x0=[1.0, 2.0]), DimensionError),
    "Q NaN": (lambda: KalmanFilter(plant(), np.full((3, 3), np.nan), R), InvalidParameterError),
    "measured out of range": (lambda: KalmanFilter(plant(), Q, 1.0, measured=[2]), InvalidParameterError),
    "measured negative": (lambda: KalmanFilter(plant(), Q, 1.0, measured=[-1]), InvalidParameterError),
    "measured duplicate": (lambda: KalmanFilter(plant(), Q, R, measured=[0, 0]), InvalidParameterError),
    "measured empty": (lambda: KalmanFilter(plant(), Q, R, measured=[]), InvalidParameterError),
    "measured not int": (lambda: KalmanFilter(plant(), Q, 1.0, measured=["y1"]), InvalidParameterError),
    "system not a LinearSystem": (lambda: KalmanFilter(A, Q, R), InvalidParameterError),
    "unknown keyword": (lambda: KalmanFilter(plant(), Q, R, x_init=[0, 0, 0]), UnknownParameterError),
    "steady unknown keyword": (lambda: SteadyStateKalmanFilter(plant(), Q, R, P0=np.eye(3)), UnknownParameterError),
    "steady R not PD": (lambda: SteadyStateKalmanFilter(plant(), Q, -R), InvalidParameterError),
    "luenberger neither": (lambda: LuenbergerObserver(plant()), InvalidParameterError),
    "luenberger both": (lambda: LuenbergerObserver(plant(), poles=[0, 0, 0], gain=np.zeros((3, 2))),
                        InvalidParameterError),
    "luenberger too few poles": (lambda: LuenbergerObserver(plant(), poles=[0.1, 0.2]), InvalidParameterError),
    "luenberger unstable pole": (lambda: LuenbergerObserver(plant(), poles=[0.1, 0.2, 1.5]), InvalidParameterError),
    "luenberger gain shape": (lambda: LuenbergerObserver(plant(), gain=np.zeros((3, 3))), DimensionError),
    "luenberger unknown keyword": (lambda: LuenbergerObserver(plant(), pole=[0.1, 0.2, 0.3]), UnknownParameterError),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_constructor_inputs_raise(case):
    make, error = BAD_INPUTS[case]
    with pytest.raises(error) as info:
        make()
    assert isinstance(info.value, RecedeError)


def test_bad_call_inputs_raise():
    kf = KalmanFilter(plant(), Q, R)
    state = kf.initial_state()
    with pytest.raises(DimensionError):
        kf.update(state, [1.0, 2.0, 3.0, 4.0])
    with pytest.raises(DimensionError):
        kf.predict(state, [1.0, 2.0])
    with pytest.raises(InvalidParameterError):
        kf.update(state, [np.nan, 0.0])
    with pytest.raises(InvalidParameterError):
        kf.update((np.zeros(3), np.eye(3)), [0.0, 0.0])
    with pytest.raises(DimensionError):
        kf.update(EstimatorState(np.zeros(2), np.eye(2)), [0.0, 0.0])
    with pytest.raises(InvalidParameterError, match="covariance"):
        kf.update(EstimatorState(np.zeros(3)), [0.0, 0.0])
    with pytest.raises(UnknownParameterError):
        kf.update(state, [0.0, 0.0], u_prev=[0.0])
    with pytest.raises(UnknownParameterError):
        kf.predict(state, [0.0], w=[0.0])
    with pytest.raises(DimensionError):
        EstimatorState(np.zeros(3), np.eye(2))


@pytest.mark.parametrize("Filter", [KalmanFilter, SteadyStateKalmanFilter])
def test_bad_noise_covariances_name_the_argument_and_the_size_expected(Filter):
    owner = Filter.__name__
    with pytest.raises(DimensionError, match=rf"^Q of {owner} must be nx=3x3 \(or a vector of 3\); got shape \(2, 2\)"):
        Filter(plant(), np.eye(2), R)
    with pytest.raises(DimensionError,
                       match=rf"^R of {owner} must be len\(measured\)=1x1 \(or a vector of 1\); got shape \(2, 2\)"):
        Filter(plant(), Q, R, measured=[1])
    with pytest.raises(InvalidParameterError, match=rf"^R of {owner} must be symmetric positive definite"):
        Filter(plant(), Q, np.diag([1.0, 0.0]))


def test_innovation_gain_names_itself_for_a_bad_state():
    kf = KalmanFilter(plant(), Q, R)
    with pytest.raises(InvalidParameterError, match=r"^The 'state' parameter of KalmanFilter\.innovation_gain must be"):
        kf.innovation_gain((np.zeros(3), np.eye(3)))
    with pytest.raises(DimensionError, match=r"^state\.x given to KalmanFilter\.innovation_gain must have nx=3"):
        kf.innovation_gain(EstimatorState(np.zeros(2), np.eye(2)))


def test_unexcited_marginal_mode_has_no_stabilising_filter_and_the_message_says_why():
    # x+ = x, y = x, Q = 0: the DARE's solution P = 0 gives L = 0, and A - L C = 1 is not stable.
    # (A, C) is observable, so the detectability check passes and the stabilising-solution check refuses it.
    sys = rc.LinearSystem(np.eye(1), np.eye(1), np.eye(1), dt=1.0)
    with pytest.raises(InvalidParameterError) as info:
        SteadyStateKalmanFilter(sys, 0.0, 1.0)
    message = str(info.value)
    assert message.startswith("The filter DARE of SteadyStateKalmanFilter has no stabilising solution")
    assert "max|eig(A - L C_m)| is 1 >= 1" in message
    assert "Q positive definite" in message  # the fix it suggests names the argument
    SteadyStateKalmanFilter(sys, 1e-6, 1.0)  # any excitation of the mode makes it stabilising
