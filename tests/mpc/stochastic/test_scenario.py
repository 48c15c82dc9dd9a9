"""ScenarioMPC: the scenario count, the reduced QP against the literal scenario program, the closed loop."""

import math

import cvxpy as cp
import numpy as np
import pytest
from scipy.stats import beta

import recede as rc
from recede.errors import InvalidParameterError

PLANT = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)
NOISE = rc.Gaussian([0.0, 0.0], np.diag([0.02**2, 0.05**2]))
SPEED = 0.5
CONS = rc.Constraints(u=(-1.0, 1.0), x=([-10.0, -10.0], [10.0, SPEED]))
WEIGHTS = rc.Weights(x=[1.0, 1.0], u=1.0, terminal="lqr")
X0 = np.array([-3.0, 0.0])


def scenario(**kw):
    return rc.ScenarioMPC(PLANT, NOISE, kw.pop("horizon", 8), constraints=kw.pop("constraints", CONS),
                          weights=WEIGHTS, **kw)


def tail(S, eps, d):
    """sum_{i<d} C(S, i) eps^i (1 - eps)^(S - i), term by term."""
    return sum(math.comb(S, i) * eps**i * (1 - eps) ** (S - i) for i in range(d))


def test_scenario_count_one_decision_is_the_closed_form():
    for eps, conf in ((0.1, 0.999), (0.05, 0.99), (0.2, 0.9), (0.01, 1 - 1e-6)):
        assert rc.mpc.scenario_count(eps, conf, 1) == math.ceil(math.log(1 - conf) / math.log(1 - eps))


def test_scenario_count_is_the_smallest_with_the_binomial_tail_below_beta():
    for eps, conf, d in ((0.1, 0.99, 8), (0.05, 0.999, 20), (0.2, 0.9, 3)):
        S = rc.mpc.scenario_count(eps, conf, d)
        assert tail(S, eps, d) <= 1 - conf < tail(S - 1, eps, d)
        assert S <= 2 / eps * (math.log(1 / (1 - conf)) + d)  # the classical sufficient count
    ctrl = scenario()
    assert ctrl.decisions == 8 and ctrl.scenarios == rc.mpc.scenario_count(0.1, 0.99, 8)
    assert ctrl.achieved_confidence >= 0.99
    assert scenario(scenarios=40).achieved_confidence < 0.99
    with pytest.raises(InvalidParameterError):
        rc.mpc.scenario_count(1.2, 0.9, 3)


@pytest.mark.parametrize("feedback", ["state", "none"])
def test_reduced_qp_equals_the_literal_scenario_program(feedback):
    """The same draws, every scenario's rows written out (S-fold), solved by cvxpy with Clarabel."""
    N, seed, T = 6, 3, 0.45
    ctrl = scenario(horizon=N, feedback=feedback, seed=seed, constraints=rc.Constraints(
        u=(-1.0, 1.0), x=([-10.0, -10.0], [10.0, SPEED]), terminal_set=rc.Box([-5.0, -T], [5.0, T])))
    S, x = ctrl.scenarios, np.array([-2.0, 0.3])
    sol = ctrl.solve(x)
    assert sol.ok
    W = NOISE.sample(np.random.default_rng(seed), S * N).reshape(S, N, 2)
    A, B, K = PLANT.A, PLANT.B, ctrl.K
    Kf = K if feedback == "state" else np.zeros_like(K)
    # every quantity as (coefficient on v, constant): x^s_{k+1} = A x^s_k + B u^s_k + w^s_k,
    # u^s_k = v_k + Kf (x^s_k - z_k), z_{k+1} = A z_k + B v_k, z_0 = x^s_0 = x
    rows, rhs = [], []
    for s_ in range(S):
        xs, zs = (np.zeros((2, N)), x.copy()), (np.zeros((2, N)), x.copy())
        for k in range(N):
            ek = np.zeros(N)
            ek[k] = 1.0
            us = (ek + Kf[0] @ (xs[0] - zs[0]), Kf[0] @ (xs[1] - zs[1]))
            rows += [us[0], -us[0]]
            rhs += [1.0 - us[1], 1.0 + us[1]]
            xs = (A @ xs[0] + np.outer(B[:, 0], us[0]), A @ xs[1] + B[:, 0] * us[1] + W[s_, k])
            zs = (A @ zs[0] + np.outer(B[:, 0], ek), A @ zs[1])
            rows.append(xs[0][1])
            rhs.append(SPEED - xs[1][1])
        for i, bound in ((0, 5.0), (1, T)):
            rows += [xs[0][i], -xs[0][i]]
            rhs += [bound - xs[1][i], bound + xs[1][i]]
    v = cp.Variable(N)
    z, cost = x, 0
    P = rc.dare(A, B, np.eye(2), np.eye(1))
    for k in range(N):
        cost += cp.sum_squares(z) + cp.square(v[k])
        z = A @ z + B[:, 0] * v[k]
    cost += cp.quad_form(z, P)
    cp.Problem(cp.Minimize(cost), [np.array(rows) @ v <= np.array(rhs)]).solve(solver=cp.CLARABEL)
    assert len(rows) == S * (3 * N + 4)
    np.testing.assert_allclose(sol.U[:, 0], v.value, atol=1e-6)


def test_closed_loop_violation_rate_is_below_the_target():
    """3000 loops: P[x2 > 0.5] at step 2 is at most the risk (99.9 % Clopper-Pearson lower bound below it);
    the scenario program bounds a joint chance constraint over the horizon, so the rate is far lower."""
    runs = 3000
    res = rc.monte_carlo(PLANT, scenario(on_failure="fallback"), X0, steps=2, disturbance=NOISE, runs=runs,
                         keep="all", seed=4)
    count = int(np.count_nonzero(res.x[:, 2, 1] > SPEED))
    lower = 0.0 if count == 0 else beta.ppf(0.0005, count, runs - count + 1)
    assert lower <= 0.1
    assert count / runs < 0.05
    assert np.all(res.status <= 1)


def test_draws_are_reproducible_and_bad_arguments_raise():
    a, b = scenario(seed=5), scenario(seed=5)
    np.testing.assert_array_equal([a(X0), a(X0)], [b(X0), b(X0)])
    with pytest.raises(InvalidParameterError, match="one number"):
        scenario(risk={"x": 0.1})
    with pytest.raises(InvalidParameterError, match="feedback"):
        scenario(feedback="disturbance")
    with pytest.raises(InvalidParameterError, match="confidence"):
        scenario(confidence=1.0)
    with pytest.raises(InvalidParameterError, match="Gaussian"):
        rc.ScenarioMPC(PLANT, rc.Box([-1, -1], [1, 1]), 5)
