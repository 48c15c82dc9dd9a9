"""StochasticMPC and the disturbance laws: tightening against independent routes, closed-loop violation rates."""

import math
import pickle

import numpy as np
import pytest
from scipy.stats import beta, norm

import recede as rc
from recede.errors import DimensionError, InvalidParameterError
from recede.mpc.stochastic._stochastic import order_statistic

PLANT = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)
NOISE = rc.Gaussian([0.0, 0.0], np.diag([0.02**2, 0.05**2]))
SPEED = 0.5  # the chance constraint P[x2 <= SPEED] >= 1 - risk
CONS = rc.Constraints(u=(-1.0, 1.0), x=([-10.0, -10.0], [10.0, SPEED]))
WEIGHTS = rc.Weights(x=[1.0, 1.0], u=1.0, terminal="lqr")
X0 = np.array([-3.0, 0.0])  # drives towards the origin at the speed limit for several steps
RISK = 0.1
CHECK_STEP = 2  # the speed constraint is active at this step (the nominal cruises at its tightened bound)


def smpc(**kw):
    return rc.StochasticMPC(PLANT, kw.pop("disturbance", NOISE), kw.pop("horizon", 8), risk=kw.pop("risk", RISK),
                            constraints=CONS, weights=WEIGHTS, **kw)


def clopper_pearson(count, n, level=0.999):
    """Two-sided Clopper-Pearson interval for a binomial proportion at ``level``."""
    a = 1.0 - level
    lo = 0.0 if count == 0 else beta.ppf(a / 2, count, n - count + 1)
    hi = 1.0 if count == n else beta.ppf(1 - a / 2, count + 1, n - count)
    return lo, hi


# -- the laws -------------------------------------------------------------------------------------------
def test_gaussian_validates_and_samples_its_moments():
    with pytest.raises(InvalidParameterError, match="positive semidefinite"):
        rc.Gaussian([0, 0], [[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(InvalidParameterError, match="symmetric"):
        rc.Gaussian([0, 0], [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(DimensionError):
        rc.Gaussian([0, 0], np.eye(3))
    with pytest.raises(InvalidParameterError, match="Generator"):
        NOISE.sample(0, 3)
    S = np.array([[2.0, 0.6], [0.6, 0.5]])
    g = rc.Gaussian([1.0, -2.0], S)
    draws = g.sample(np.random.default_rng(0), 200_000)
    assert draws.shape == (200_000, 2)
    np.testing.assert_allclose(draws.mean(axis=0), [1.0, -2.0], atol=0.01)
    np.testing.assert_allclose(np.cov(draws.T), S, atol=0.02)
    singular = rc.Gaussian([0.0, 0.0], [[0.0, 0.0], [0.0, 1.0]])  # disturbs the second state only
    assert np.all(singular.sample(np.random.default_rng(1), 100)[:, 0] == 0.0)
    again = pickle.loads(pickle.dumps(g))
    np.testing.assert_array_equal(again.covariance, g.covariance)


def test_empirical_draws_rows_of_its_samples():
    data = np.arange(10.0).reshape(5, 2)
    e = rc.Empirical(data)
    draws = e.sample(np.random.default_rng(0), 1000)
    assert draws.shape == (1000, 2) and set(map(tuple, draws)) <= set(map(tuple, data))
    np.testing.assert_allclose(e.mean, data.mean(axis=0))
    np.testing.assert_allclose(e.covariance, np.cov(data.T, bias=True))
    assert rc.Empirical([0.1, 0.2, 0.3]).dim == 1
    with pytest.raises(DimensionError):
        rc.Empirical([[1.0, 2.0]])
    with pytest.raises(InvalidParameterError):
        rc.Empirical([[1.0, np.nan], [0.0, 0.0]])


def test_monte_carlo_draws_from_a_law():
    mpc = rc.LinearMPC(PLANT, 3, weights=rc.Weights(x=[1, 1], u=1))
    res = rc.monte_carlo(PLANT, mpc, [0.0, 0.0], steps=50, disturbance=NOISE, runs=40, keep="all")
    w = res.w.reshape(-1, 2)
    np.testing.assert_allclose(w.std(axis=0), [0.02, 0.05], rtol=0.1)
    with pytest.raises(InvalidParameterError, match="vertex"):
        rc.monte_carlo(PLANT, mpc, [0.0, 0.0], steps=2, disturbance=NOISE, runs=2, mode="vertex")
    with pytest.raises(DimensionError):
        rc.monte_carlo(PLANT, mpc, [0.0, 0.0], steps=2, disturbance=rc.Gaussian([0.0], [[1.0]]), runs=2)


# -- tightening against independent routes ---------------------------------------------------------------
def test_gaussian_tightening_equals_the_quantile_of_the_summed_covariance():
    ctrl = smpc()
    A_K = PLANT.A + PLANT.B @ ctrl.K
    H = ctrl.constraint_sets["x"].A
    z = norm.ppf(1 - RISK)
    table = ctrl.tightening["x"]
    for t in range(6):  # Sigma_t = sum_{j<t} A_K^j W A_K^j', written out
        S = sum(np.linalg.matrix_power(A_K, j) @ NOISE.covariance @ np.linalg.matrix_power(A_K, j).T
                for j in range(t))
        S = np.zeros((2, 2)) if t == 0 else S
        np.testing.assert_allclose(table[t], z * np.sqrt(np.diag(H @ S @ H.T)), rtol=1e-12, atol=1e-15)
    S_far = sum(np.linalg.matrix_power(A_K, j) @ NOISE.covariance @ np.linalg.matrix_power(A_K, j).T
                for j in range(400))
    np.testing.assert_allclose(table[-1], z * np.sqrt(np.diag(H @ S_far @ H.T)), rtol=1e-9)
    # input rows: the quantile of f' K e
    F = ctrl.constraint_sets["u"].A
    np.testing.assert_allclose(ctrl.tightening["u"][-1], z * np.sqrt(np.diag(F @ ctrl.K @ S_far @ ctrl.K.T @ F.T)),
                               rtol=1e-9)


def test_gaussian_tightening_matches_simulated_error_quantiles():
    ctrl = smpc()
    A_K = PLANT.A + PLANT.B @ ctrl.K
    rng = np.random.default_rng(5)
    e = np.zeros((200_000, 2))
    for _ in range(4):
        e = e @ A_K.T + NOISE.sample(rng, e.shape[0])
    H = ctrl.constraint_sets["x"].A
    np.testing.assert_allclose(np.quantile(e @ H.T, 1 - RISK, axis=0), ctrl.tightening["x"][4], rtol=0.02)


def test_sampled_tightening_covers_the_exact_one_at_its_confidence():
    exact = smpc().tightening["x"]
    sampled = smpc(method="sampling", samples=20_000, confidence=0.99).tightening["x"]
    rows = min(exact.shape[0], sampled.shape[0]) - 1
    # at confidence 0.99 the sampled quantile lies above the exact one (a few rows may not: they are 1 %)
    assert np.mean(sampled[1:rows] >= exact[1:rows]) > 0.9
    np.testing.assert_allclose(sampled[1:rows], exact[1:rows], rtol=0.1)  # about 2.3 sd of the order statistic
    # an empirical law: resampling its rows; the sample covariance gives about the same numbers
    data = NOISE.sample(np.random.default_rng(2), 4000)
    emp = smpc(disturbance=rc.Empirical(data))
    assert emp.method == "sampling"
    np.testing.assert_allclose(emp.tightening["x"][-1], exact[-1], rtol=0.1)
    with pytest.raises(InvalidParameterError, match="at least"):
        smpc(method="sampling", samples=10, confidence=0.99)


def test_order_statistic_against_the_binomial_sum():
    for M, eps, conf in ((100, 0.1, 0.9), (1000, 0.05, 0.99), (50, 0.3, 0.5)):
        k = order_statistic(M, eps, conf)

        def coverage(k):  # P[Bin(M, 1 - eps) <= k - 1], summed term by term
            return sum(math.comb(M, i) * (1 - eps) ** i * eps ** (M - i) for i in range(k))
        assert coverage(k) >= conf > coverage(k - 1)
    assert order_statistic(10, 0.1, 0.99) == 0  # 1 - 0.9^10 = 0.65 < 0.99: no order statistic works
    assert order_statistic(44, 0.1, 0.99) == 44  # 1 - 0.9^44 = 0.990: only the maximum


# -- the closed loop ---------------------------------------------------------------------------------------
def violations(ctrl, runs=10_000):
    res = rc.monte_carlo(PLANT, ctrl, X0, steps=CHECK_STEP, disturbance=NOISE, runs=runs, keep="all", seed=11)
    assert np.all(res.status == 0)
    return int(np.count_nonzero(res.x[:, CHECK_STEP, 1] > SPEED)), runs


def test_closed_loop_violation_rate_is_the_target_and_the_nominal_mpc_violates_more():
    """10^4 closed loops: P[x2 > 0.5] at step 2, where the constraint is active.

    With indirect feedback the tightening is exact, so the rate equals the risk: the two-sided 99.9 %
    Clopper-Pearson interval must reach down to 0.1 (the rate is at most the target) and up to it (the
    tightening is not conservative). The nominal LinearMPC (soft, untightened) violates about half the time.
    """
    count, n = violations(smpc())
    lo, hi = clopper_pearson(count, n)
    assert lo <= RISK <= hi, (count / n, lo, hi)
    count, n = violations(smpc(initialization="reset"))
    assert clopper_pearson(count, n)[0] <= RISK
    nominal = rc.LinearMPC(PLANT, 8, weights=WEIGHTS,
                           constraints=rc.Constraints(u=(-1, 1), x=([-10, -10], [10, SPEED]), soft={"x": 1e4}))
    count_n, n = violations(nominal)
    assert clopper_pearson(count_n, n)[0] > RISK and count_n > 3 * count


def test_indirect_feedback_keeps_the_nominal_state_and_restarts_per_run():
    ctrl = smpc()
    sol = ctrl.solve(X0)
    assert sol.ok and sol.X.shape == (9, 2) and sol.U.shape == (8, 1)
    np.testing.assert_allclose(sol.X[0], X0)
    x1 = PLANT.A @ X0 + PLANT.B @ sol.u + np.array([0.01, -0.03])
    sol1 = ctrl.solve(x1)
    # the prediction starts at the measured state, the constrained plan at the previous plan's z_1
    np.testing.assert_allclose(sol1.X[0], x1, atol=1e-12)
    z1 = PLANT.A @ X0 + PLANT.B @ sol.U[0]
    np.testing.assert_allclose(ctrl._track.Z[0], z1, atol=1e-12)
    # recursive feasibility: the constraints act on the nominal z only, so any measured state is feasible now
    far = ctrl.solve(np.array([40.0, 9.0]))
    assert far.ok and ctrl.replace().solve(np.array([40.0, 9.0])).status is rc.Status.INFEASIBLE
    fresh = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_allclose(fresh(X0), sol.u, atol=1e-10)
    assert ctrl.certificate().ok


def test_bad_arguments_raise():
    with pytest.raises(InvalidParameterError, match="Gaussian"):
        rc.StochasticMPC(PLANT, rc.Box([-1, -1], [1, 1]), 5)
    with pytest.raises(InvalidParameterError, match="risk"):
        smpc(risk=1.5)
    with pytest.raises(InvalidParameterError, match="risk"):
        smpc(risk={"x": 0.1, "w": 0.1})
    with pytest.raises(InvalidParameterError, match="soft"):
        rc.StochasticMPC(PLANT, NOISE, 5, constraints=rc.Constraints(x=(-1, 1), soft={"x": 10.0}))
    with pytest.raises(InvalidParameterError, match="gaussian"):
        smpc(disturbance=rc.Empirical(np.zeros((5, 2))), method="gaussian")
    with pytest.raises(DimensionError):
        smpc(disturbance=rc.Gaussian([0.0], [[1.0]]))


# -- the sampled tightening is exactly the k-th order statistic ----------------------------------------------
def _least_k(M, risk, conf):
    """The least k with P[Bin(M, 1 - risk) <= k - 1] >= conf, summed term by term (math.comb, no SciPy)."""
    p = 1.0 - risk
    total = 0.0
    for k in range(1, M + 1):
        total += math.comb(M, k - 1) * p ** (k - 1) * risk ** (M - k + 1)
        if total >= conf:
            return k, total - math.comb(M, k - 1) * p ** (k - 1) * risk ** (M - k + 1)
    raise AssertionError("no order statistic reaches the confidence")


class _Recording:
    """A law that records every draw, so that the test rebuilds the error trajectories itself."""

    def __init__(self, law):
        self.law, self.draws = law, []

    def sample(self, rng, n):
        w = self.law.sample(rng, n)
        self.draws.append(w.copy())
        return w


@pytest.mark.parametrize("samples, risks, conf", [(44, [0.1, 0.1, 0.1, 0.1, 0.1, 0.1], 0.99),
                                                  (200, [0.1, 0.2, 0.05, 0.3, 0.1, 0.15], 0.9)])
def test_sampled_tightening_is_the_kth_order_statistic(samples, risks, conf):
    from recede.mpc.stochastic._stochastic import sampled_tightening
    ctrl = smpc()
    A_K = PLANT.A + PLANT.B @ ctrl.K
    H = np.vstack([ctrl.constraint_sets["x"].A, ctrl.constraint_sets["u"].A @ ctrl.K])
    assert H.shape[0] == len(risks)
    ages = 6
    law = _Recording(NOISE)
    table = sampled_tightening(A_K, law, H, np.array(risks), ages, samples, conf, np.random.default_rng(3))
    assert table.shape == (ages + 1, H.shape[0])
    e = np.zeros((samples, 2))  # e_0 = 0, e_{t+1} = A_K e_t + w_t, from the recorded draws
    values = []
    for t in range(ages + 1):
        values.append(e @ H.T)
        e = e @ A_K.T + law.draws[t]
    for i, risk in enumerate(risks):
        k, below = _least_k(samples, risk, conf)
        assert below < conf  # the (k-1)-th would break the confidence bound
        if samples == 44:
            assert k == 44  # 1 - 0.9^44 = 0.9903: only the maximum covers the 0.9-quantile at 0.99
        for t in range(1, ages):
            col = values[t][:, i]
            tol = 1e-12 * (1.0 + np.abs(col).max())
            q = table[t, i]
            assert np.sum(col < q - tol) == k - 1, (t, i, k)  # exactly k - 1 draws lie below it
            assert np.sum(col <= q + tol) >= k
        # the last row holds the largest order statistic over every age
        assert table[ages, i] == pytest.approx(max(np.sort(values[t][:, i])[k - 1] for t in range(ages + 1)),
                                               rel=1e-12, abs=1e-15)
