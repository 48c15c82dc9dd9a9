"""StochasticMPC and the disturbance laws: tightening against independent routes, closed-loop violation rates."""

import math
import pickle

import numpy as np
import pytest
from scipy.stats import beta, norm

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, UnknownParameterError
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
    # the first component is 0 up to eigh's round-off: LAPACK gives the eigenvectors of this covariance as
    # e1, e2 to a few eps (not bit for bit on every build), and 100 standard normal draws stay below 6
    draws = singular.sample(np.random.default_rng(1), 100)
    assert np.abs(draws[:, 0]).max() <= 100 * np.finfo(float).eps * 6
    assert 0.7 < draws[:, 1].std() < 1.3  # unit variance: the second state is disturbed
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


# -- the per-step path: predicted means, cost, failure policy, call checks ------------------------------------
def test_error_horizon_is_the_first_age_where_the_power_has_decayed():
    from recede.mpc.stochastic._stochastic import error_horizon
    A = np.array([[0.5, 0.2], [0.0, 0.5]])

    def first(tol, cap):  # brute force: the least t >= 1 with ||A^t||_2 <= tol, else cap
        return next((t for t in range(1, cap + 1) if np.linalg.norm(np.linalg.matrix_power(A, t), 2) <= tol), cap)
    for tol in (1e-1, 1e-3, 1e-9):
        t = first(tol, 1000)
        assert error_horizon(A, tol, 1000) == t
        assert error_horizon(A, tol, t) == t  # found at the cap itself
        assert error_horizon(A, tol, t - 1) == t - 1  # not found: the cap
        assert error_horizon(A, tol, t + 1) == t
    assert error_horizon(np.zeros((2, 2)), 1e-9, 10) == 1  # A_K^1 = 0: one step
    assert error_horizon(np.eye(2), 1e-9, 7) == 7  # never decays


def test_order_statistic_at_the_exact_existence_threshold():
    # 1 - (1 - 1/2)^2 = 3/4 exactly: a quantile exists (the maximum, k = 2) at confidence 3/4, not above it
    assert order_statistic(2, 0.5, 0.75) == 2
    assert order_statistic(2, 0.5, 0.75 + 1e-12) == 0
    assert order_statistic(1, 0.5, 0.5) == 1
    # k = 1 (the minimum) when risk^M >= confidence: P[Bin(M, 1 - risk) <= 0] = risk^M
    assert order_statistic(3, 0.9, 0.729) == 1 and order_statistic(3, 0.9, 0.73) == 2


def test_sampled_tightening_refuses_too_few_samples_and_takes_the_minimum_for_k_1():
    from recede.mpc.stochastic._stochastic import sampled_tightening
    ctrl = smpc()
    A_K = PLANT.A + PLANT.B @ ctrl.K
    H = np.array([[0.0, 1.0]])
    with pytest.raises(InvalidParameterError, match="10 samples cannot give a quantile at risk 0.1"):
        sampled_tightening(A_K, NOISE, H, np.array([0.1]), 3, 10, 0.99, np.random.default_rng(0))
    law = _Recording(NOISE)
    table = sampled_tightening(A_K, law, np.vstack([H, H]), np.array([0.99, 0.5]), 3, 5, 0.9,
                               np.random.default_rng(1))
    assert order_statistic(5, 0.99, 0.9) == 1 and order_statistic(5, 0.5, 0.9) > 1
    e = np.zeros((5, 2))
    for t in range(3):
        np.testing.assert_allclose(table[t, 0], (e @ H.T).min(), rtol=1e-12, atol=1e-15)
        e = e @ A_K.T + law.draws[t]
    assert np.all(table[:3, 1] >= table[:3, 0])


def test_certificate_names_its_checks():
    cert = smpc().certificate()
    assert cert.controller == "StochasticMPC" and cert.ok
    assert [c.name for c in cert.checks] == ["Z_f invariant for A + B K with K Z_f inside U - p_sup",
                                             "Z_f inside X - q_sup"]
    assert repr(cert).startswith("RobustCertificate(StochasticMPC: ok")


def _mean_law():
    return rc.Gaussian([0.004, -0.01], NOISE.covariance)


def _output_plant():
    return rc.LinearSystem(PLANT.A, PLANT.B, [[0.0, 1.0]], dt=1.0)  # y = x2 (C is not the identity)


def test_predicted_means_follow_the_model_and_the_cost_is_theirs():
    """Solution.X, .U are the means of x and u under u = v + K (x - z) and w with a non-zero mean: they obey
    E x+ = A E x + B E u + mean, start at the measured x, and the cost is DESIGN.md's sum over them with the
    DARE solution (terminal="lqr") on the last state; Y = X C'."""
    from scipy.linalg import solve_discrete_are
    law, plant, N = _mean_law(), _output_plant(), 6
    ctrl = rc.StochasticMPC(plant, law, N, risk=RISK, weights=WEIGHTS,
                            constraints=rc.Constraints(u=(-1.0, 1.0), y=(-10.0, SPEED)))
    A, B, C = plant.A, plant.B, plant.C
    P = solve_discrete_are(A, B, np.eye(2), np.eye(1))
    rng = np.random.default_rng(4)
    x = X0.copy()
    for step in range(4):
        sol = ctrl.solve(x)
        assert sol.ok and sol.X.shape == (N + 1, 2) and sol.U.shape == (N, 1) and sol.Y.shape == (N + 1, 1)
        np.testing.assert_allclose(sol.X[0], x, atol=1e-12)
        for k in range(N):
            np.testing.assert_allclose(sol.X[k + 1], A @ sol.X[k] + B @ sol.U[k] + law.mean, atol=1e-10)
        np.testing.assert_allclose(sol.Y, sol.X @ C.T, atol=1e-12)
        np.testing.assert_allclose(sol.u, sol.U[0], atol=1e-12)  # e_0 = x - z_0 enters u and its mean alike
        J = sum(sol.X[k] @ sol.X[k] + sol.U[k] @ sol.U[k] for k in range(N)) + sol.X[N] @ P @ sol.X[N]
        np.testing.assert_allclose(sol.cost, J, rtol=1e-9)
        assert isinstance(sol.iterations, int) and sol.iterations >= 0 and sol.solve_time > 0.0
        assert isinstance(sol.active_set, tuple) and isinstance(sol.message, str) and sol.cause is None
        assert ctrl._track.age == step + 1  # the error age: time since the first call
        x = A @ x + B @ sol.u + law.sample(rng, 1)[0]
    # the nominal state carried to the next step is the plan's z_1, rolled out from z_0 with v_0
    Z = ctrl._track.Z
    np.testing.assert_allclose(ctrl._track.nominal, A @ Z[0] + B @ ctrl._track.V[0], atol=1e-12)
    for k in range(N):
        np.testing.assert_allclose(Z[k + 1], A @ Z[k] + B @ ctrl._track.V[k], atol=1e-12)


class _Failing:
    """The controller's backend, reporting INFEASIBLE while ``failing`` is set (a solver that gives up)."""

    def __init__(self, inner):
        self.inner, self.name, self.failing = inner, inner.name, False

    def solve(self, theta, active=True):
        res = self.inner.solve(theta, active)
        if not self.failing:
            return res
        return res._replace(z=np.full_like(res.z, np.nan), status=rc.Status.INFEASIBLE, message="forced failure",
                            active=())


def _failing(ctrl):
    backend = _Failing(ctrl._backend)
    object.__setattr__(ctrl, "_backend", backend)
    return backend


def test_fallback_replays_the_plan_with_its_feedback_and_then_k_z():
    """After one optimal solve, failed solves apply v_j + K (x - z_j) of that plan, j = 1, 2, ..., continued by
    z_j = (A + B K)^(j - N) z_N, v_j = K z_j beyond the horizon; ctrl(x) applies the same moves. The nominal
    state and error age advance by one each step, and the next optimal solve starts from that nominal state."""
    N = 3
    ctrl, twin = smpc(horizon=N, on_failure="fallback"), smpc(horizon=N, on_failure="fallback")
    A, B, K = PLANT.A, PLANT.B, ctrl.K
    A_K = A + B @ K
    x0 = np.array([-1.0, 0.2])  # feasible with the short horizon
    first = ctrl.solve(x0)
    assert first.ok
    np.testing.assert_allclose(twin(x0), first.u, atol=1e-12)
    Zp, Vp = first.X.copy(), first.U.copy()  # zero-mean noise, z_0 = x: the means are the nominal plan
    backend, twin_backend = _failing(ctrl), _failing(twin)
    backend.failing = twin_backend.failing = True
    rng = np.random.default_rng(8)
    x, u = x0, first.u
    for j in range(1, N + 3):
        x = A @ x + B @ u + NOISE.sample(rng, 1)[0]
        z = Zp[j] if j <= N else np.linalg.matrix_power(A_K, j - N) @ Zp[N]
        v = Vp[j] if j < N else K @ z
        sol = ctrl.solve(x)
        assert sol.status is rc.Status.FALLBACK and sol.cause is rc.Status.INFEASIBLE and np.isnan(sol.cost)
        assert sol.message == f"forced failure; applied step {j} of the last optimal plan with its feedback"
        np.testing.assert_allclose(sol.u, v + K @ (x - z), atol=1e-10)
        np.testing.assert_allclose(twin(x), sol.u, atol=1e-10)
        # the prediction: from x, the plan's steps j..j+N with their feedback (means of x and u)
        assert sol.X.shape == (N + 1, 2) and sol.U.shape == (N, 1)
        np.testing.assert_allclose(sol.X[0], x, atol=1e-12)
        np.testing.assert_allclose(sol.U[0], sol.u, atol=1e-10)
        for k in range(N):
            np.testing.assert_allclose(sol.X[k + 1], A @ sol.X[k] + B @ sol.U[k], atol=1e-10)
        np.testing.assert_allclose(sol.Y, sol.X, atol=1e-12)
        assert (sol.active_set, ctrl._track.index, ctrl._track.age) == ((), j, j + 1)
        np.testing.assert_allclose(ctrl._track.nominal, A @ z + B @ v, atol=1e-10)
        u = sol.u
    nominal = ctrl._track.nominal.copy()
    backend.failing = False
    again = ctrl.solve(A @ x + B @ u)
    assert again.ok and ctrl._track.age == N + 4
    np.testing.assert_allclose(ctrl._track.Z[0], nominal, atol=1e-12)


def test_failures_without_a_plan_or_with_raise_report_and_raise():
    far = np.array([40.0, 9.0])  # infeasible at the first call (no plan yet)
    for policy, note in (("raise", ""), ("fallback", "; no earlier plan to fall back on")):
        ctrl = smpc(on_failure=policy)
        sol = ctrl.solve(far)
        assert sol.status is rc.Status.INFEASIBLE and sol.cause is None and sol.active_set == ()
        assert np.isnan(sol.cost) and sol.u.shape == (1,) and np.isnan(sol.u).all()
        assert sol.U.shape == (8, 1) and np.isnan(sol.U).all()
        assert sol.X.shape == (9, 2) and np.isnan(sol.X).all() and sol.Y.shape == (9, 2) and np.isnan(sol.Y).all()
        assert sol.message.endswith(note) and isinstance(sol.iterations, int) and sol.solve_time >= 0.0
        with pytest.raises(rc.errors.InfeasibleError):
            ctrl(far)
    ny1 = rc.StochasticMPC(_output_plant(), NOISE, 4, constraints=rc.Constraints(u=(-1.0, 1.0), y=(-10.0, SPEED)))
    assert ny1.solve(far).Y.shape == (5, 1)
    ctrl = smpc()  # on_failure="raise" with a plan: the failure is reported, not replayed
    ctrl.solve(X0)
    _failing(ctrl).failing = True
    sol = ctrl.solve(X0)
    assert sol.status is rc.Status.INFEASIBLE and sol.message == "forced failure" and np.isnan(sol.u).all()
    with pytest.raises(rc.errors.InfeasibleError):
        ctrl(X0)


def test_reset_initialization_restarts_the_error_at_the_measured_state():
    ctrl = smpc(initialization="reset")
    sol = ctrl.solve(X0)
    assert ctrl._track.age == 1
    x1 = PLANT.A @ X0 + PLANT.B @ sol.u + np.array([0.01, -0.03])
    ctrl.solve(x1)
    np.testing.assert_allclose(ctrl._track.Z[0], x1, atol=1e-12)  # z_0 = x (age 0) while that QP is feasible
    assert ctrl._track.age == 1
    nominal = ctrl._track.nominal.copy()
    far = ctrl.solve(np.array([40.0, 9.0]))  # z_0 = x is infeasible there: the shifted plan's z_1 instead
    assert far.ok and ctrl._track.age == 2
    np.testing.assert_allclose(ctrl._track.Z[0], nominal, atol=1e-12)
    indirect = smpc()
    indirect.solve(X0)
    indirect.solve(x1)
    assert indirect._track.age == 2  # indirect feedback never resets


def test_call_arguments_are_checked_and_named():
    import re
    for name in ("StochasticMPC.solve", "StochasticMPC.__call__"):
        ctrl = smpc()
        call = ctrl.solve if name.endswith("solve") else ctrl
        with pytest.raises(InvalidParameterError, match=re.escape(name) + " regulates to the origin"):
            call(X0, r=[1.0, 0.0])
        with pytest.raises(InvalidParameterError, match=re.escape(name) + " regulates to the origin"):
            call(X0, v=[1.0])
        with pytest.raises(UnknownParameterError, match=re.escape(name) + " got unknown keyword argument"):
            call(X0, horizon=3)
        with pytest.raises(DimensionError, match=re.escape(f"u_prev of {name} must have shape (1,)")):
            call(X0, u_prev=[0.0, 0.0])
        with pytest.raises(DimensionError, match=re.escape(f"x of {name} must have shape (2,)")):
            call([1.0, 2.0, 3.0])
        u = call(X0, u_prev=[0.3])  # accepted and ignored
        u = u.u if name.endswith("solve") else u
        np.testing.assert_allclose(u, smpc()(X0), atol=1e-12)


def test_repr_states_the_design():
    text = repr(smpc())
    assert text.startswith("StochasticMPC(nx=2, nu=1, horizon=8, risk=(0.1, 0.1), initialization='indirect', "
                           "method='gaussian'; QP: 8 variables, ")
    assert text.endswith(" rows)")


# -- survivors of the mutation run (docs/testing.md) ---------------------------------------------------------
def test_gaussian_tightening_with_a_mean_shifts_by_the_propagated_mean():
    """w with a non-zero mean: row t is H m_t + z sqrt(diag(H S_t H')) with m_t = sum_{j<t} A_K^j mean, and the
    last row is the supremum over every age (the sums written out to 400 terms, and their limit)."""
    law = _mean_law()
    ctrl = smpc(disturbance=law)
    A_K = PLANT.A + PLANT.B @ ctrl.K
    H = np.vstack([ctrl.constraint_sets["x"].A, ctrl.constraint_sets["u"].A @ ctrl.K])
    z = norm.ppf(1 - RISK)
    table = np.hstack([ctrl.tightening["x"], ctrl.tightening["u"]])

    def row(t):
        powers = [np.linalg.matrix_power(A_K, j) for j in range(t)]
        m = sum((Pj @ law.mean for Pj in powers), np.zeros(2))
        S = sum((Pj @ law.covariance @ Pj.T for Pj in powers), np.zeros((2, 2)))
        return H @ m + z * np.sqrt(np.diag(H @ S @ H.T))
    for t in range(table.shape[0] - 1):
        np.testing.assert_allclose(table[t], row(t), rtol=1e-9, atol=1e-12)
    far = [row(t) for t in range(table.shape[0] - 1, 400, 7)] + [row(400)]
    np.testing.assert_allclose(table[-1], np.max(far, axis=0), rtol=1e-9, atol=1e-12)
    zero = smpc()
    zero_mean = np.hstack([zero.tightening["x"], zero.tightening["u"]])
    assert np.max(np.abs(table[-1] - zero_mean[-1])) > 1e-3  # the mean is felt


class _OffPpf:
    """scipy.stats.binom with a ppf off by ``offset`` steps (its cdf exact): order_statistic must not rely on ppf."""

    def __init__(self, offset):
        from scipy.stats import binom
        self.binom, self.offset = binom, offset

    def ppf(self, q, n, p):
        return max(0.0, float(self.binom.ppf(q, n, p)) + self.offset)

    def cdf(self, k, n, p):
        return self.binom.cdf(k, n, p)


@pytest.mark.parametrize("offset", [-3, -1, 1, 3])
def test_order_statistic_is_the_least_k_whatever_the_error_of_ppf(offset, monkeypatch):
    from recede.mpc.stochastic import _stochastic
    cases = [(100, 0.1, 0.9), (1000, 0.05, 0.99), (50, 0.3, 0.5), (3, 0.5, 0.5), (3, 0.9, 0.729), (2, 0.5, 0.75),
             (44, 0.1, 0.99), (200, 0.2, 0.95)]
    expected = [order_statistic(*case) for case in cases]
    monkeypatch.setattr(_stochastic, "binom", _OffPpf(offset))
    for case, k in zip(cases, expected):
        M, eps, conf = case
        assert _stochastic.order_statistic(*case) == k, (case, offset)
        # k is the least with P[Bin(M, 1 - eps) <= k - 1] >= conf, summed term by term
        cover = [sum(math.comb(M, i) * (1 - eps) ** i * eps ** (M - i) for i in range(j)) for j in (k - 1, k)]
        assert cover[1] >= conf * (1 - 1e-12) and cover[0] < conf, (case, cover)
    assert expected[3] == 2 and expected[4] == 1  # the exact thresholds: cdf(1; 3, 1/2) = 1/2, 0.9^3 = 0.729


def test_fallback_and_failure_solutions_keep_the_output_shapes():
    """With y = x2 (ny = 1 < nx = 2): X has nx columns and Y = X C' one, on a fallback and on a failure;
    a fallback reports the failed solve's iterations and time."""
    plant = _output_plant()
    ctrl = rc.StochasticMPC(plant, NOISE, 3, constraints=rc.Constraints(u=(-1.0, 1.0), y=(-10.0, SPEED)),
                            on_failure="fallback")
    x0 = np.array([-1.0, 0.2])
    assert ctrl.solve(x0).ok
    _failing(ctrl).failing = True
    sol = ctrl.solve(x0)
    assert sol.status is rc.Status.FALLBACK
    assert sol.X.shape == (4, 2) and sol.Y.shape == (4, 1)
    np.testing.assert_allclose(sol.Y, sol.X @ plant.C.T, atol=1e-12)
    np.testing.assert_allclose(sol.X[0], x0, atol=1e-12)
    assert isinstance(sol.iterations, int) and sol.iterations >= 0
    assert isinstance(sol.solve_time, float) and sol.solve_time >= 0.0
    fresh = rc.StochasticMPC(plant, NOISE, 3, constraints=rc.Constraints(u=(-1.0, 1.0), y=(-10.0, SPEED)))
    failed = fresh.solve(np.array([40.0, 9.0]))
    assert not failed.ok and failed.X.shape == (4, 2) and failed.Y.shape == (4, 1)
