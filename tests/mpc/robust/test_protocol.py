"""The controller protocol of the robust and stochastic controllers: export(), constraint_specs(), cost_terms(),
reset().

export() is what code generation will read, so it is checked by an independent route: the exported ParametricQP
is solved by cvxpy with Clarabel at the theta the controller used, and the exported expressions at that point
must give the controller's own move, plan, predictions and cost.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from support.robust_cases import CLARABEL, case

import recede as rc
from recede.estimation import SetMembershipEstimator

pytestmark = pytest.mark.numerics

GAUSS = rc.Gaussian([0.0, 0.0], np.diag([0.01**2, 0.03**2]))
# Clarabel at 1e-9 against DAQP/OSQP (OSQP polished): the points agree to ~1e-7 on these small QPs (strictly
# convex in the nominal inputs); 1e-5 leaves a margin of 100 and is far below the moves' scale (|u| <= 1)
TOL = 1e-5


def _solve(qp: rc.qp.ParametricQP, theta: np.ndarray) -> np.ndarray:
    """The exported QP at theta, by cvxpy + Clarabel (dense data; equality rows as equalities)."""
    H = qp.H.toarray() if hasattr(qp.H, "toarray") else np.asarray(qp.H)
    A = qp.A.toarray() if hasattr(qp.A, "toarray") else np.asarray(qp.A)
    f, lo, hi = qp.vectors(theta)
    z = cp.Variable(qp.n_variables)
    H = 0.5 * (H + H.T)
    rows = []
    eq = np.asarray(qp.equality)
    if eq.any():
        rows.append(A[eq] @ z == hi[eq])
    for bound, sign in ((hi, 1.0), (lo, -1.0)):
        keep = ~eq & np.isfinite(bound)
        if keep.any():
            rows.append(sign * (A[keep] @ z) <= sign * bound[keep])
    for bound, sign in ((qp.ub, 1.0), (qp.lb, -1.0)):
        keep = np.isfinite(bound)
        if keep.any():
            rows.append(sign * z[keep] <= sign * bound[keep])
    # psd_wrap: H is PSD but singular in the multipliers of DisturbanceFeedbackMPC (cvxpy would check it)
    problem = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(H)) + f @ z), rows)
    problem.solve(solver="CLARABEL", **CLARABEL)
    assert problem.status == "optimal", problem.status
    return np.asarray(z.value)


def _robust(name: str):
    c = case("notes", horizon=5)
    if name == "OutputFeedbackTubeMPC":
        return rc.OutputFeedbackTubeMPC(c.plant, c.W, rc.Box([-0.01, -0.01], [0.01, 0.01]), c.horizon,
                                        x_hat0=c.x0 + np.array([0.005, 0.0]), **c.kwargs()), c.x0
    cls = getattr(rc, name)
    return cls(c.plant, c.W, c.horizon, **c.kwargs()), c.x0


EXPORTED = ["TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC"]


@pytest.mark.parametrize("name", EXPORTED)
def test_export_reproduces_the_robust_step(name: str) -> None:
    ctrl, x = _robust(name)
    measured = ctrl.model.C @ x if name == "OutputFeedbackTubeMPC" else x  # the first call plans at x_hat0
    sol = ctrl.solve(measured)
    assert sol.ok
    theta = ctrl.estimate if name == "OutputFeedbackTubeMPC" else x
    exp = ctrl.export()
    assert exp.horizon == ctrl.horizon and exp.model is ctrl.model and exp.solver == ctrl.solver
    assert exp.qp is ctrl.qp and exp.layout.size == exp.qp.n_parameters == ctrl.nx
    z = _solve(exp.qp, theta)
    np.testing.assert_allclose(exp.extra["move"].evaluate(z, theta), sol.u, atol=TOL)
    np.testing.assert_allclose(z[exp.u_index], sol.U, atol=TOL)
    N = ctrl.horizon
    for what, value in (("U", sol.U), ("X", sol.X), ("Y", sol.Y)):
        np.testing.assert_allclose(exp.expressions[what].evaluate(z, theta).reshape(value.shape), value, atol=TOL)
    assert sol.X.shape == (N + 1, ctrl.nx)
    assert exp.qp.objective(z, theta) == pytest.approx(sol.cost, rel=1e-6, abs=1e-6)
    if name == "OutputFeedbackTubeMPC":
        np.testing.assert_allclose(exp.extra["observer"]["L"], ctrl.L)


def test_export_reproduces_the_stochastic_step() -> None:
    c = case("notes", horizon=5)
    ctrl = rc.StochasticMPC(c.plant, GAUSS, c.horizon, **c.kwargs())
    sol = ctrl.solve(c.x0)
    assert sol.ok
    exp = ctrl.export()
    nx = ctrl.nx
    theta = np.concatenate([c.x0, c.x0, exp.extra["tightening"][0]])  # first call: z_0 = x at error age 0
    assert theta.shape == (exp.qp.n_parameters,) and exp.layout.x == slice(0, nx)
    z = _solve(exp.qp, theta)
    np.testing.assert_allclose(exp.extra["move"].evaluate(z, theta), sol.u, atol=TOL)
    for what, value in (("U", sol.U), ("X", sol.X), ("Y", sol.Y)):
        np.testing.assert_allclose(exp.expressions[what].evaluate(z, theta).reshape(value.shape), value, atol=TOL)
    assert exp.qp.objective(z, theta) == pytest.approx(sol.cost, rel=1e-6, abs=1e-6)


def test_export_reproduces_the_scenario_step() -> None:
    c = case("notes", horizon=4)
    ctrl = rc.ScenarioMPC(c.plant, GAUSS, c.horizon, scenarios=50, seed=3, **c.kwargs())
    sol = ctrl.solve(c.x0)
    assert sol.ok
    exp = ctrl.export()
    # the draws as the docstring states them: law.sample(default_rng(seed), S N) reshaped to (S, N nx)
    W = GAUSS.sample(np.random.default_rng(3), 50 * ctrl.horizon).reshape(50, -1)
    theta = np.concatenate([c.x0, (W @ exp.extra["scenario_map"]).max(axis=0)])
    assert theta.shape == (exp.qp.n_parameters,) and exp.extra["scenarios"] == 50
    z = _solve(exp.qp, theta)
    np.testing.assert_allclose(exp.extra["move"].evaluate(z, theta), sol.u, atol=TOL)
    np.testing.assert_allclose(z[exp.u_index], sol.U, atol=TOL)
    np.testing.assert_allclose(exp.expressions["X"].evaluate(z, theta).reshape(sol.X.shape), sol.X, atol=TOL)
    # the cost of a plan counts the x terms of theta only (tau enters the rows, not the cost)
    assert exp.qp.objective(z, np.concatenate([c.x0, np.zeros(theta.size - 2)])) == pytest.approx(
        sol.cost, rel=1e-6, abs=1e-6)


def _features(x):
    return np.array([[0.7, 0.05 * x[1]], [1.0, 0.0]])


BOUND = np.array([[0.7, 0.15], [1.0, 0.0]])  # |Phi_ij(x)| on |x_2| <= 3 (as in test_adaptive)


def test_adaptive_controllers_have_no_export_and_judge_a_loop_by_their_stage_weights() -> None:
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)
    est = SetMembershipEstimator(rc.Box([-0.15, -1.0], [0.15, 1.0]), rc.Box([-0.01, -0.01], [0.01, 0.01]))
    design = dict(weights=rc.Weights(x=[1.0, 1.0], u=1.0), constraints=rc.Constraints(u=(-1.0, 1.0), x=(-3.0, 3.0)))
    learned = rc.AdaptiveRobustMPC(plant, 5, features=_features, estimator=est, feature_bound=BOUND, **design)
    nominal = learned.replace(cost_model="nominal")
    # the learned model moves the predictions, not the weights: both cost models report the same stage cost
    for ctrl in (learned, nominal):
        terms = ctrl.cost_terms()
        assert terms.kind == "quadratic" and set(terms.weights) >= {"Qx", "Ru"}
        np.testing.assert_array_equal(terms.weights["Qx"], np.eye(2))
        np.testing.assert_array_equal(terms.weights["Ru"], np.eye(1))
    with pytest.raises(rc.errors.InvalidParameterError, match="has no parametric QP to export"):
        learned.export()
    kinds = {(s.signal, s.kind) for s in learned.constraint_specs()}
    assert {("u", "hard"), ("x", "hard"), ("x", "tightened"), ("u", "tightened"), ("x_N", "tightened")} <= kinds


@pytest.mark.parametrize("name", EXPORTED)
def test_constraint_specs_report_the_nominal_sets_as_hard(name: str) -> None:
    ctrl, _ = _robust(name)
    specs = ctrl.constraint_specs()
    hard = {s.signal: s for s in specs if s.kind == "hard" and s.lo is not None}
    np.testing.assert_allclose(hard["x"].hi, [5.0, 5.0])
    np.testing.assert_allclose(hard["u"].lo, [-1.0])
    for spec in specs:
        assert spec.kind in ("hard", "tightened")
        if spec.kind == "tightened":
            assert spec.nominal is not None and spec.set is not None
            # what the QP imposes lies inside the set it was tightened from
            assert spec.set.is_subset(spec.nominal if isinstance(spec.nominal, rc.Polytope)
                                      else spec.nominal.to_polytope(), tol=1e-9)
    terms = ctrl.cost_terms()
    assert terms.kind == "quadratic"
    np.testing.assert_allclose(terms.weights["Qx"], np.eye(2))
    np.testing.assert_allclose(terms.weights["Ru"], [[10.0]])


def test_stochastic_constraints_are_chance_constraints_with_their_risk() -> None:
    c = case("notes", horizon=5)
    ctrl = rc.StochasticMPC(c.plant, GAUSS, c.horizon, risk={"x": 0.05, "u": 0.2}, **c.kwargs())
    chance = {s.signal: s for s in ctrl.constraint_specs() if s.kind == "chance"}
    assert chance["x"].risk == 0.05 and chance["u"].risk == 0.2
    np.testing.assert_allclose(chance["x"].hi, [5.0, 5.0])
    tightened = [s for s in ctrl.constraint_specs() if s.kind == "tightened"]
    assert {s.signal for s in tightened} == {"x", "u"} and all(s.nominal is not None for s in tightened)
    scenario = rc.ScenarioMPC(c.plant, GAUSS, c.horizon, risk=0.1, scenarios=20, **c.kwargs())
    assert {s.kind for s in scenario.constraint_specs()} == {"chance"}
    assert all(s.risk == 0.1 for s in scenario.constraint_specs())


def test_reset_starts_a_new_loop() -> None:
    """After reset() a controller repeats a fresh one's loop exactly: plan, estimate, learning, nominal state."""
    c = case("notes", horizon=5)
    V = rc.Box([-0.01, -0.01], [0.01, 0.01])
    est = SetMembershipEstimator(rc.Box([-0.15, -1.0], [0.15, 1.0]), V)
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)
    design = dict(weights=rc.Weights(x=[1.0, 1.0], u=1.0), constraints=rc.Constraints(u=(-1.0, 1.0), x=(-3.0, 3.0)))
    controllers = [
        (rc.OutputFeedbackTubeMPC(c.plant, c.W, V, c.horizon, **c.kwargs()), c.plant.A, c.plant.B, c.x0),
        (rc.StochasticMPC(c.plant, GAUSS, c.horizon, **c.kwargs()), c.plant.A, c.plant.B, c.x0),
        (rc.AdaptiveRobustMPC(plant, 5, features=_features, estimator=est, feature_bound=BOUND, **design),
         plant.A, plant.B, np.array([1.0, 0.2])),
        (rc.TubeMPC(c.plant, c.W, c.horizon, on_failure="fallback", **c.kwargs()), c.plant.A, c.plant.B, c.x0),
    ]
    for ctrl, A, B, x0 in controllers:
        def loop(k, x=x0):
            us = []
            for _ in range(4):
                u = k(x)
                us.append(u)
                x = A @ x + B @ u + 0.005
            return np.array(us)
        first = loop(ctrl)
        ctrl.reset()
        np.testing.assert_array_equal(loop(ctrl), first)
        np.testing.assert_array_equal(loop(ctrl.replace()), first)
