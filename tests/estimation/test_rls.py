"""RLS and Bayesian RLS against batch least squares and the closed-form Gaussian posterior."""

import numpy as np
import pytest
import scipy.stats
from numpy.testing import assert_allclose

from recede.errors import DimensionError, InvalidParameterError, UnknownParameterError
from recede.estimation import RLS, BayesianRLS, EstimatorState
from recede.sets import Ellipsoid


def _batch(Phis, ys, lam, P0, a0):
    """Weighted, regularised least squares by numpy.linalg.lstsq on stacked, scaled rows."""
    t = len(Phis)
    root = np.linalg.cholesky(np.linalg.inv(P0)).T  # root' root = P0^-1
    rows = [np.sqrt(lam**t) * root]
    rhs = [np.sqrt(lam**t) * root @ a0]
    for i, (Phi, y) in enumerate(zip(Phis, ys), start=1):
        w = np.sqrt(lam ** (t - i))
        rows.append(w * Phi)
        rhs.append(w * y)
    a, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    H = lam**t * np.linalg.inv(P0) + sum(lam ** (t - i) * Phi.T @ Phi for i, Phi in enumerate(Phis, start=1))
    return a, np.linalg.inv(H)


@pytest.mark.parametrize("lam, ny", [(1.0, 1), (0.9, 1), (0.97, 2)])
def test_rls_equals_weighted_batch_least_squares(lam, ny):
    rng = np.random.default_rng(3)
    n = 3
    P0 = np.diag([10.0, 5.0, 2.0])
    a0 = rng.normal(size=n)
    est = RLS(n, forgetting=lam, initial_covariance=P0, initial_estimate=a0)
    a_true = np.array([1.0, -2.0, 0.5])
    state = est.initial_state()
    Phis, ys = [], []
    for _ in range(40):
        Phi = rng.normal(size=(ny, n))
        y = Phi @ a_true + 0.1 * rng.normal(size=ny)
        state = est.update(state, Phi[0] if ny == 1 else Phi, y[0] if ny == 1 else y)
        Phis.append(Phi)
        ys.append(y)
        a_batch, P_batch = _batch(Phis, ys, lam, P0, a0)
        assert_allclose(state.x, a_batch, atol=1e-10, rtol=0)
        assert_allclose(state.P, P_batch, atol=1e-10, rtol=1e-9)


def test_rls_without_forgetting_converges_and_predicts():
    rng = np.random.default_rng(0)
    est = RLS(2)
    state = est.initial_state()
    for _ in range(200):
        phi = rng.normal(size=2)
        state = est.update(state, phi, phi @ [2.0, -1.0] + 0.01 * rng.normal())
    assert_allclose(state.x, [2.0, -1.0], atol=5e-3)
    assert_allclose(est.predict(state, [1.0, 1.0]), [1.0], atol=1e-2)


def test_covariance_reset_restores_initial_covariance_and_tracks_a_jump():
    rng = np.random.default_rng(1)
    plain = RLS(1, initial_covariance=100.0)
    reset = RLS(1, initial_covariance=100.0, reset=0.02)
    s_plain, s_reset = plain.initial_state(), reset.initial_state()
    resets = 0
    for k in range(400):
        a = 1.0 if k < 200 else 3.0
        phi = rng.normal(size=1)
        y = phi @ [a] + 0.05 * rng.normal()
        s_plain = plain.update(s_plain, phi, y)
        before = np.trace(s_reset.P)
        s_reset = reset.update(s_reset, phi, y)
        if np.trace(s_reset.P) > before:
            resets += 1
            assert_allclose(s_reset.P, [[100.0]])
        assert np.trace(s_reset.P) >= 0.02
    assert resets >= 2
    assert abs(s_reset.x[0] - 3.0) < 0.05
    assert abs(s_plain.x[0] - 3.0) > 0.3  # without reset the gain has died out: stuck near the mean


def test_rls_validation():
    with pytest.raises(InvalidParameterError, match="forgetting"):
        RLS(2, forgetting=1.5)
    with pytest.raises(InvalidParameterError, match="initial_covariance"):
        RLS(2, initial_covariance=[1.0, -1.0])
    with pytest.raises(InvalidParameterError, match="reset"):
        RLS(2, initial_covariance=1.0, reset=5.0)
    with pytest.raises(UnknownParameterError):
        RLS(2, forget=0.9)
    est = RLS(2)
    with pytest.raises(DimensionError, match="phi"):
        est.update(est.initial_state(), [1.0, 2.0, 3.0], 1.0)
    with pytest.raises(DimensionError, match="y"):
        est.update(est.initial_state(), np.ones((2, 2)), [1.0])
    with pytest.raises(InvalidParameterError, match="state"):
        est.update((np.zeros(2), np.eye(2)), [1.0, 2.0], 1.0)
    with pytest.raises(AttributeError):
        est.forgetting = 0.5  # type: ignore[misc]


def test_bayesian_rls_equals_batch_gaussian_posterior():
    rng = np.random.default_rng(5)
    n, ny = 3, 2
    S0 = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.1], [0.0, 0.1, 0.5]])
    R = np.array([[0.2, 0.05], [0.05, 0.1]])
    m0 = np.array([0.5, 0.0, -0.5])
    est = BayesianRLS(n, prior_covariance=S0, noise_covariance=R, prior_mean=m0)
    state = est.initial_state()
    Phis, ys = [], []
    for _ in range(25):
        Phi = rng.normal(size=(ny, n))
        y = rng.normal(size=ny)
        state = est.update(state, Phi, y)
        Phis.append(Phi)
        ys.append(y)
    Phi_all, y_all = np.vstack(Phis), np.concatenate(ys)
    Rinv = np.kron(np.eye(len(Phis)), np.linalg.inv(R))
    prec = np.linalg.inv(S0) + Phi_all.T @ Rinv @ Phi_all
    Sigma = np.linalg.inv(prec)
    mean = Sigma @ (np.linalg.solve(S0, m0) + Phi_all.T @ Rinv @ y_all)
    assert_allclose(state.P, Sigma, atol=1e-12)
    assert_allclose(state.x, mean, atol=1e-10)
    E = est.confidence_ellipsoid(state, 0.9)
    assert isinstance(E, Ellipsoid)
    assert_allclose(E.shape, scipy.stats.chi2.ppf(0.9, n) * Sigma, atol=1e-12)
    radius = est.error_bound(state, 0.9)
    assert_allclose(E.support(np.eye(n)) - mean, np.sqrt(np.diag(E.shape)), atol=1e-12)
    assert radius >= np.sqrt(np.diag(E.shape)).max() - 1e-12


def test_confidence_ellipsoid_coverage_matches_probability():
    rng = np.random.default_rng(11)
    n, runs, samples = 3, 400, 15
    S0 = np.diag([1.0, 0.5, 2.0])
    est = BayesianRLS(n, prior_covariance=S0, noise_covariance=0.3)
    probabilities = (0.5, 0.9)
    hits = np.zeros(2, dtype=int)
    for _ in range(runs):
        a = rng.multivariate_normal(np.zeros(n), S0)
        state = est.initial_state()
        for _ in range(samples):
            phi = rng.normal(size=n)
            state = est.update(state, phi, phi @ a + np.sqrt(0.3) * rng.normal())
        for j, p in enumerate(probabilities):
            hits[j] += bool(est.confidence_ellipsoid(state, p).contains(a))
    for j, p in enumerate(probabilities):
        # two-sided binomial bound at 1e-4: fails only if the coverage is wrong
        lo, hi = scipy.stats.binom.ppf([5e-5, 1 - 5e-5], runs, p)
        assert lo <= hits[j] <= hi, (p, hits[j], lo, hi)


def test_bayesian_rls_validation():
    with pytest.raises(InvalidParameterError, match="noise_covariance"):
        BayesianRLS(2, prior_covariance=1.0, noise_covariance=0.0)
    est = BayesianRLS(2, prior_covariance=1.0, noise_covariance=[0.1, 0.2])
    with pytest.raises(DimensionError, match="noise_covariance"):
        est.update(est.initial_state(), [1.0, 2.0], 1.0)
    with pytest.raises(InvalidParameterError, match="probability"):
        est.confidence_ellipsoid(est.initial_state(), 1.0)
    assert isinstance(est.initial_state(), EstimatorState)


# -- survivors of the mutation run (docs/testing.md) ---------------------------------------------------------
def _feed(est, steps, ny, seed):
    rng = np.random.default_rng(seed)
    state = est.initial_state()
    for _ in range(steps):
        Phi = rng.normal(size=(ny, est.n_params))
        y = rng.normal(size=ny)
        state = est.update(state, Phi[0] if ny == 1 else Phi, y[0] if ny == 1 else y)
    return state


def test_bayesian_rls_predicts_the_output_of_the_posterior_mean():
    est = BayesianRLS(3, prior_covariance=np.diag([2.0, 1.0, 0.5]), noise_covariance=np.diag([0.1, 0.3]))
    state = _feed(est, 6, 2, 1)
    Phi = np.array([[1.0, -2.0, 0.5], [0.3, 0.0, 4.0]])
    assert_allclose(est.predict(state, Phi), Phi @ state.x, rtol=1e-12, atol=1e-14)
    scalar = BayesianRLS(2, prior_covariance=1.0, noise_covariance=0.2)
    state = _feed(scalar, 4, 1, 2)
    out = scalar.predict(state, [1.5, -0.5])
    assert out.shape == (1,)
    assert_allclose(out, [1.5 * state.x[0] - 0.5 * state.x[1]], rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("make, ny", [
    (lambda: RLS(3, forgetting=0.95, initial_covariance=np.diag([4.0, 3.0, 2.0]), initial_estimate=[0.1, -0.2, 0.3],
                 reset=5.0), 1),
    (lambda: BayesianRLS(3, prior_covariance=np.diag([2.0, 1.0, 0.5]), noise_covariance=0.3,
                         prior_mean=[1.0, 0.0, -1.0]), 2),  # a scalar noise variance serves any ny
    (lambda: BayesianRLS(3, prior_covariance=np.diag([2.0, 1.0, 0.5]), noise_covariance=np.diag([0.1, 0.4]),
                         prior_mean=[1.0, 0.0, -1.0]), 2),
])
def test_estimators_pickle_with_their_settings(make, ny):
    import pickle
    est = make()
    again = pickle.loads(pickle.dumps(est))
    assert type(again) is type(est) and again.n_params == est.n_params and repr(again) == repr(est)
    first, second = again.initial_state(), est.initial_state()
    assert_allclose(first.x, second.x, rtol=1e-14, atol=0)
    assert_allclose(first.P, second.P, rtol=1e-14, atol=0)
    a, b = _feed(again, 30, ny, 5), _feed(est, 30, ny, 5)  # forgetting and reset act on these 30 updates
    assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-14)
    assert_allclose(a.P, b.P, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("est", [RLS(2), BayesianRLS(2, prior_covariance=1.0, noise_covariance=0.1)])
def test_bad_calls_name_the_method_and_the_argument(est):
    name = type(est).__name__
    state = est.initial_state()
    with pytest.raises(DimensionError, match=rf"\b{name}\.update\b"):
        est.update(state, [1.0, 2.0, 3.0], 1.0)
    with pytest.raises(DimensionError, match=rf"\b{name}\.update\b"):
        est.update(EstimatorState(np.zeros(3), np.eye(3)), [1.0, 2.0], 1.0)
    with pytest.raises(DimensionError, match=rf"\b{name}\.update\b"):
        est.update(state, [1.0, 2.0], [1.0, 2.0])
    with pytest.raises(DimensionError, match=rf"\b{name}\.predict\b"):
        est.predict(state, [1.0, 2.0, 3.0])
    with pytest.raises(DimensionError, match=rf"\b{name}\.predict\b"):
        est.predict(EstimatorState(np.zeros(3), np.eye(3)), [1.0, 2.0])


def _posterior(seed=2):
    rng = np.random.default_rng(seed)
    est = BayesianRLS(2, prior_covariance=np.diag([1.0, 4.0]), noise_covariance=0.5)
    state = est.initial_state()
    for _ in range(3):
        state = est.update(state, rng.normal(size=2), rng.normal())
    return est, state


def test_error_bound_is_the_farthest_point_of_the_confidence_ellipsoid():
    est, state = _posterior()
    for p in (0.5, 0.95, 0.999):
        E = est.confidence_ellipsoid(state, p)
        lam, V = np.linalg.eigh(state.P)
        v = V[:, -1]  # the ellipsoid's longest semi-axis, of length sqrt(chi2 lambda_max)
        farthest = E.support(v) - v @ state.x
        assert_allclose(est.error_bound(state, p), farthest, rtol=1e-10)
        assert_allclose(est.error_bound(state, p), np.sqrt(scipy.stats.chi2.ppf(p, 2) * lam[-1]), rtol=1e-12)
    # the defaults are probability 0.95
    assert est.error_bound(state) == est.error_bound(state, 0.95)
    assert_allclose(est.confidence_ellipsoid(state).shape, est.confidence_ellipsoid(state, 0.95).shape,
                    rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("p", [0.0, -0.1, 1.0, 1.5, float("nan"), "0.9"])
def test_probability_outside_the_open_unit_interval_is_refused(p):
    est, state = _posterior()
    for method in (est.error_bound, est.confidence_ellipsoid):
        with pytest.raises(InvalidParameterError, match=r"^The 'probability' parameter of BayesianRLS must be"):
            method(state, p)
    with pytest.raises(InvalidParameterError, match=r"must be a finite number > 0\.0\. Got -0\.1"):
        est.error_bound(state, -0.1)


def test_bayesian_queries_name_themselves_for_a_bad_state():
    est, _ = _posterior()
    for method in ("error_bound", "confidence_ellipsoid"):
        with pytest.raises(InvalidParameterError, match=rf"^The 'state' argument of BayesianRLS\.{method} must be"):
            getattr(est, method)((np.zeros(2), np.eye(2)))
        with pytest.raises(DimensionError, match=rf"^The state given to BayesianRLS\.{method} must hold n_params=2"):
            getattr(est, method)(EstimatorState(np.zeros(3), np.eye(3)))


@pytest.mark.parametrize("est", [RLS(2), BayesianRLS(2, prior_covariance=1.0, noise_covariance=0.1)])
def test_measurement_vectors_of_any_orientation_and_their_size_message(est):
    name = type(est).__name__
    state = est.initial_state()
    Phi = np.array([[1.0, 0.5], [0.2, -1.0]])
    flat = est.update(state, Phi, [1.0, 2.0])
    for y in ([[1.0], [2.0]], [[1.0, 2.0]]):  # a column or a row reads as the vector
        again = est.update(state, Phi, y)
        assert_allclose(again.x, flat.x, rtol=1e-12, atol=1e-12)  # the same update once y is a vector
    with pytest.raises(DimensionError, match=rf"^y of {name}\.update must have rows of phi=2 entries; got 3"):
        est.update(state, Phi, [1.0, 2.0, 3.0])


def test_summaries_of_the_least_squares_estimators():
    assert repr(RLS(2)) == "RLS(n_params=2, forgetting=1, reset=none)"
    assert repr(RLS(2, forgetting=0.98, reset=1e-3)) == "RLS(n_params=2, forgetting=0.98, reset=trace < 0.001)"
    assert repr(BayesianRLS(2, prior_covariance=1.0, noise_covariance=0.1)) == "BayesianRLS(n_params=2, noise=scalar)"
    assert repr(BayesianRLS(2, prior_covariance=1.0, noise_covariance=np.diag([0.1, 0.2, 0.3]))) == (
        "BayesianRLS(n_params=2, noise=3x3)")
