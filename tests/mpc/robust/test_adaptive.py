"""AdaptiveRobustMPC (uncertainty cancellation) and AdaptiveTighteningMPC (learned cost, fixed tightening)."""

import itertools
import pickle

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InfeasibleError, InvalidParameterError
from recede.estimation import RLS, SetMembershipEstimator
from recede.sets import disturbance_reachable_sets

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[0.5], [1.0]])
PLANT = rc.LinearSystem(A, B, dt=1.0)
PHI0 = np.array([0.7, 1.0])           # a constant force, partly unmatched (B is (0.5, 1))
X2_MAX = 3.0
V = rc.Box([-0.01, -0.01], [0.01, 0.01])
THETA0 = rc.Box([-0.15, -1.0], [0.15, 1.0])
M = np.array([[0.7, 0.05 * X2_MAX], [1.0, 0.0]])
DESIGN = dict(weights=rc.Weights(x=[1.0, 1.0], u=1.0, terminal="lqr"),
              constraints=rc.Constraints(u=(-1.0, 1.0), x=(-X2_MAX, X2_MAX)))


def features(x):
    """Phi(x) = [[0.7, 0.05 x_2], [1, 0]]: g(x) = Phi(x) a is affine in x (simulable as a linear plant)."""
    return np.array([[0.7, 0.05 * x[1]], [1.0, 0.0]])


def nonlinear_features(x):
    return np.array([[0.7, 0.15 * np.sin(x[1])], [1.0, 0.0]])


def tightening_features(x, u):
    return np.array([[0.7, 0.05 * x[1]], [1.0, 0.0]])


def armpc(horizon=5, feats=features, **kw):
    return rc.AdaptiveRobustMPC(PLANT, horizon, features=feats, estimator=SetMembershipEstimator(THETA0, V),
                                feature_bound=M, **DESIGN, **kw)


def g_box():
    a_max = np.array([0.15, 1.0])
    return rc.Box(-M @ a_max, M @ a_max)


def tube():
    G = g_box()
    return rc.TubeMPC(PLANT, rc.Box(np.asarray(G.lo) - 0.01, np.asarray(G.hi) + 0.01), 5, **DESIGN)


def true_plant(a):
    """x+ = (A + a_2 [[0, 0.05], [0, 0]]) x + B u + (0.7, 1) a_1 + v as a LinearSystem plus a shifted Box."""
    A_true = A + a[1] * np.array([[0.0, 0.05], [0.0, 0.0]])
    c = PHI0 * a[0]
    return rc.LinearSystem(A_true, B, dt=1.0), rc.Box(c - 0.01, c + 0.01)


def run_loop(ctrl, a, x0, steps, rng, feats=features, vertex=True):
    """Closed loop x+ = A x + B u + Phi(x) a + v, v at random vertices of V; records per-step data."""
    x = np.array(x0, dtype=float)
    record = []
    for _ in range(steps):
        sol = ctrl.solve(x)
        record.append(dict(x=x.copy(), u=sol.u.copy(), status=sol.status, sigma=ctrl.scales,
                           set=ctrl.estimator_state.parameter_set, D=ctrl.compound_disturbance()))
        v = np.where(rng.integers(0, 2, 2) == 1, 0.01, -0.01) if vertex else rng.uniform(-0.01, 0.01, 2)
        x = A @ x + B @ sol.u + feats(x) @ a + v
    return record


# -- construction: the split, D and the tightening ---------------------------------------------------------
def test_left_inverse_and_split():
    ctrl = armpc()
    Bp = ctrl.B_pinv
    np.testing.assert_allclose(Bp @ B, np.eye(1), atol=1e-14)
    np.testing.assert_allclose((np.eye(2) - ctrl.matched) @ B, 0.0, atol=1e-14)
    np.testing.assert_allclose(Bp, np.linalg.pinv(B), atol=1e-14)  # full column rank: the pseudo-inverse


def test_compound_disturbance_by_vertex_enumeration():
    """D = (I - BB+) G + BB+ G~(0) + V: its support against brute force over the vertices of the boxes."""
    ctrl = armpc()
    D = ctrl.compound_disturbance()
    P = ctrl.matched
    G = g_box()
    rho0 = np.array([0.15, 1.0])  # Theta_0 half-widths
    err = M @ rho0
    corners = lambda lo, hi: np.array(list(itertools.product(*zip(lo, hi))))
    Gv = corners(G.lo, G.hi)
    Ev = corners(-err, err)      # the box holding Phi(x) (a - a_hat) (sum of the per-parameter boxes)
    Vv = corners(V.lo, V.hi)
    rng = np.random.default_rng(3)
    for d in rng.normal(size=(25, 2)):
        brute = max(d @ (np.eye(2) - P) @ g for g in Gv) + max(d @ P @ e for e in Ev) + max(d @ v for v in Vv)
        assert D.support(d) <= brute + 1e-12
        # the per-parameter boxes sum to the box of half-widths M rho exactly in each direction of P' d
        per_param = sum(np.abs(P.T @ d) @ (M[:, j] * rho0[j]) for j in range(2))
        exact = max(d @ (np.eye(2) - P) @ g for g in Gv) + per_param + max(d @ v for v in Vv)
        np.testing.assert_allclose(D.support(d), exact, rtol=1e-12, atol=1e-14)
    # with the estimation error gone, only the unmatched part and V are left
    D0 = ctrl.compound_disturbance([0.0, 0.0])
    for d in rng.normal(size=(10, 2)):
        brute = max(d @ (np.eye(2) - P) @ g for g in Gv) + max(d @ v for v in Vv)
        np.testing.assert_allclose(D0.support(d), brute, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("sigma", [[1.0, 1.0], [0.3, 0.0], [0.0, 0.7]])
def test_tightening_is_the_reachable_sets_of_D(sigma):
    """The QP's affine-in-sigma tightening equals X - E_k with E_k from recede.sets at D(sigma)."""
    ctrl = armpc()
    D = ctrl.compound_disturbance(sigma)
    E = disturbance_reachable_sets(A + B @ ctrl.K, D, ctrl.horizon)
    sets = ctrl.adaptive.sets(np.array(sigma))
    X, U = ctrl.constraint_sets["x"], ctrl.planned_input_set
    for k in range(ctrl.horizon):
        np.testing.assert_allclose(sets["x"][k].b, X.b - np.atleast_1d(E[k].support(X.A)), atol=1e-12)
        np.testing.assert_allclose(sets["u"][k].b, U.b - np.atleast_1d(E[k].support(U.A @ ctrl.K)), atol=1e-12)
    Xf = ctrl.terminal_set
    np.testing.assert_allclose(sets["terminal"][0].b, Xf.b - np.atleast_1d(E[ctrl.horizon].support(Xf.A)),
                               atol=1e-12)
    # the input set left for ubar is U - B+ G
    G = g_box()
    np.testing.assert_allclose(U.b, 1.0 - float((np.abs(ctrl.B_pinv) @ np.asarray(G.hi))[0]), atol=1e-12)


def test_certificate_holds():
    cert = armpc().certificate()
    assert cert.ok, cert


# -- closed loops ----------------------------------------------------------------------------------------------
def test_closed_loop_set_contains_truth_D_shrinks_and_stays_feasible():
    """At disturbance vertices and extreme parameters: Theta_t holds a, sigma and D never grow, every solve is
    optimal (recursive feasibility), X and U hold."""
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(16, 2))
    for a in ([0.15, 1.0], [-0.15, -1.0], [0.15, -1.0], [0.05, 0.3]):
        a = np.array(a)
        ctrl = armpc(feats=nonlinear_features)
        record = run_loop(ctrl, a, [2.5, -0.5], 15, rng, feats=nonlinear_features)
        prev_sigma, prev_h = np.ones(2), np.full(16, np.inf)
        for step in record:
            assert step["status"] is rc.Status.OPTIMAL
            assert step["set"].contains(a, tol=1e-9)
            assert np.all(step["sigma"] <= prev_sigma + 1e-15)
            h = np.array([step["D"].support(d) for d in directions])
            assert np.all(h <= prev_h + 1e-12)
            prev_sigma, prev_h = step["sigma"], h
            assert np.all(np.abs(step["x"]) <= X2_MAX + 1e-9) and abs(step["u"][0]) <= 1.0 + 1e-9
        assert record[-1]["sigma"].max() < 0.5  # it did learn


def test_shifted_plan_is_feasible_for_the_retightened_problem():
    """The recursive-feasibility argument, checked along a closed loop at noise vertices: the plan of time t,
    shifted with the disturbance feedback, meets the constraints tightened with D(sigma_t), and the problem
    re-tightened with the new, smaller D(sigma_{t+1}) only has larger right-hand sides."""
    rng = np.random.default_rng(5)
    a = np.array([0.15, -1.0])
    ctrl = armpc(feats=nonlinear_features)
    A_K = A + B @ ctrl.K
    N = ctrl.horizon
    x = np.array([2.9, -0.3])
    sol = ctrl.solve(x)
    worst = np.inf
    for _ in range(12):
        v = np.where(rng.integers(0, 2, 2) == 1, 0.01, -0.01)
        x_next = A @ x + B @ sol.u + nonlinear_features(x) @ a + v
        d = x_next - sol.X[1]                      # e(t+1): the compound disturbance of this step
        Xc = [sol.X[k + 1] + np.linalg.matrix_power(A_K, k) @ d for k in range(N)]
        Uc = [sol.U[k + 1] + ctrl.K @ np.linalg.matrix_power(A_K, k) @ d for k in range(N - 1)] + [ctrl.K @ Xc[-1]]
        Xc.append(A_K @ Xc[-1])
        old = ctrl.tightened                       # tightened with D(sigma_t)
        sol = ctrl.solve(x_next)                   # takes in the sample, shrinks D, re-tightens
        assert sol.status is rc.Status.OPTIMAL
        new = ctrl.tightened
        for k in range(N):
            worst = min(worst, np.min(old["x"][k].b - old["x"][k].A @ Xc[k]),
                        np.min(old["u"][k].b - old["u"][k].A @ Uc[k]))
            assert np.all(new["x"][k].b >= old["x"][k].b - 1e-12) and np.all(new["u"][k].b >= old["u"][k].b - 1e-12)
        worst = min(worst, np.min(old["terminal"][0].b - old["terminal"][0].A @ Xc[N]))
        assert np.all(new["terminal"][0].b >= old["terminal"][0].b - 1e-12)
        x = x_next
    assert -1e-9 <= worst < 0.1, worst  # feasible, and not by a wide margin (the check bites)


def test_infeasibility_is_reported():
    ctrl = armpc()
    sol = ctrl.solve(np.array([0.0, 2.9]))
    assert sol.status is rc.Status.INFEASIBLE and not sol.usable
    with pytest.raises(InfeasibleError):
        armpc()(np.array([0.0, 2.9]))


def test_feasible_set_agrees_with_the_qp():
    ctrl = armpc()
    F = ctrl.feasible_set()
    rng = np.random.default_rng(8)
    assert [2.0, 0.0] in F and [0.0, 2.9] not in F
    for x in rng.uniform(-3.0, 3.0, size=(12, 2)):
        margin = float(np.min(F.b - F.A @ x))
        if abs(margin) > 1e-7:  # on the boundary either answer is right
            assert (margin > 0) == ctrl.replace().solve(x).ok, x


def constant_force(x):
    """Phi(x) = (0.7, 1)': a constant force of unknown size a (in [-0.15, 0.15]), partly unmatched."""
    return PHI0.reshape(2, 1)


def test_monte_carlo_keeps_constraints_and_beats_tube():
    """1000 closed loops each, w = (0.7, 1) a + v uniform or at vertices of V: no violation, no failure, and a
    lower mean cost than tube MPC designed for the whole a priori range G + V."""
    a = 0.12
    W = rc.Box(PHI0 * a - 0.01, PHI0 * a + 0.01)
    ctrl = rc.AdaptiveRobustMPC(PLANT, 4, features=constant_force, feature_bound=PHI0.reshape(2, 1),
                                estimator=SetMembershipEstimator(rc.Box([-0.15], [0.15]), V), refinements=0,
                                **DESIGN)  # constant features: the offsets are exact without refinement
    G = 0.15 * PHI0
    base = rc.TubeMPC(PLANT, rc.Box(-G - 0.01, G + 0.01), 4, **DESIGN)
    x0s = np.array([[0.5, 0.0], [-0.5, 0.2], [0.2, -0.3], [0.0, 0.0]])
    kw = dict(disturbance=W, runs=1000, mode=["uniform", "vertex"], seed=7, keep="summary", chunk_size=250)
    mc_a = rc.monte_carlo(PLANT, ctrl, x0s, 4, **kw)
    mc_t = rc.monte_carlo(PLANT, base, x0s, 4, **kw)
    for mc in (mc_a, mc_t):
        assert not mc.failures and np.all(mc.completed == 4)
        assert all(int(np.sum(c)) == 0 for c in mc.violation_count.values())
    assert np.mean(mc_a.cost) < 0.8 * np.mean(mc_t.cost), (np.mean(mc_a.cost), np.mean(mc_t.cost))


def test_monte_carlo_resets_the_estimator_between_runs():
    a = np.array([0.12, 0.6])
    plant, W = true_plant(a)
    kw = dict(disturbance=W, runs=6, seed=1, chunk_size=6)
    auto = rc.monte_carlo(plant, armpc(), [2.0, 0.0], 6, reset="auto", **kw)
    fresh = rc.monte_carlo(plant, armpc(), [2.0, 0.0], 6, reset="replace", **kw)
    assert auto.reset == "state"
    np.testing.assert_allclose(auto.x, fresh.x, atol=1e-9)


def test_pickle_replace_and_learning_state():
    ctrl = armpc()
    x = np.array([1.0, 0.2])
    u1 = ctrl(x)
    copy = pickle.loads(pickle.dumps(ctrl))
    np.testing.assert_allclose(copy(x), u1, atol=1e-12)   # a fresh loop: same first move
    x2 = A @ x + B @ u1 + features(x) @ np.array([0.1, 0.2])
    ctrl(x2)
    assert ctrl.samples == 1 and ctrl.replace().samples == 0
    assert ctrl.replace(cost_model="nominal").cost_model == "nominal"


def test_cost_models_differ_only_in_cost():
    """The nominal-cost variant plans on xbar; both satisfy the same constraints, the learned one uses the
    learned unmatched term (zero at a = 0, where both agree)."""
    x = np.array([1.5, -0.3])
    learned, nominal = armpc(), armpc(cost_model="nominal")
    np.testing.assert_allclose(learned.solve(x).U, nominal.solve(x).U, atol=1e-7)  # a_hat = 0 at the start


def test_inconsistent_sequence_is_reported():
    ctrl = armpc()
    ctrl(np.array([1.0, 0.0]))
    with pytest.raises(InfeasibleError, match="successive samples"):
        ctrl(np.array([-2.5, 2.0]))


def test_bad_inputs():
    est = SetMembershipEstimator(THETA0, V)
    with pytest.raises(InvalidParameterError, match="features"):
        rc.AdaptiveRobustMPC(PLANT, 5, features=np.eye(2), estimator=est, feature_bound=M)
    with pytest.raises(DimensionError, match="features"):
        rc.AdaptiveRobustMPC(PLANT, 5, features=lambda x: np.ones((3, 2)), estimator=est, feature_bound=M)
    with pytest.raises(DimensionError, match="n_params"):
        rc.AdaptiveRobustMPC(PLANT, 5, features=lambda x: np.ones((2, 3)), estimator=est, feature_bound=M)
    with pytest.raises(InvalidParameterError, match="SetMembershipEstimator"):
        rc.AdaptiveRobustMPC(PLANT, 5, features=features, estimator=RLS(2), feature_bound=M)
    with pytest.raises(InvalidParameterError, match="feature_bound"):
        rc.AdaptiveRobustMPC(PLANT, 5, features=features, estimator=est, feature_bound=-M)
    with pytest.raises(InvalidParameterError, match="full column rank"):
        rc.AdaptiveRobustMPC(rc.LinearSystem(A, np.hstack([B, B]), dt=1.0), 5, features=features, estimator=est,
                             feature_bound=M)
    poly_noise = SetMembershipEstimator(THETA0, rc.Polytope(np.vstack([np.eye(2), -np.eye(2)]), 0.01 * np.ones(4)))
    with pytest.raises(InvalidParameterError, match="Box"):
        rc.AdaptiveRobustMPC(PLANT, 5, features=features, estimator=poly_noise, feature_bound=M)
    with pytest.raises(InvalidParameterError, match="cost_model"):
        armpc(cost_model="exact")
    with pytest.raises(InvalidParameterError, match="too large|empty|excludes"):
        rc.AdaptiveRobustMPC(PLANT, 5, features=features, estimator=SetMembershipEstimator(
            rc.Box([-5.0, -1.0], [5.0, 1.0]), V), feature_bound=M, **DESIGN)
    with pytest.raises(TypeError):
        armpc(unknown=1)


# -- AdaptiveTighteningMPC ------------------------------------------------------------------------------------
def ct_design(W=None):
    G = g_box()
    W = rc.Box(np.asarray(G.lo) - 0.01, np.asarray(G.hi) + 0.01) if W is None else W
    return W


def test_tightening_mpc_without_learning_is_constraint_tightening_mpc():
    """Zero features: the learned model is the nominal one, and the QP is ConstraintTighteningMPC's."""
    W = ct_design()
    zero = rc.AdaptiveTighteningMPC(PLANT, W, 5, features=lambda x, u: np.zeros((2, 1)), estimator=RLS(1),
                                    **DESIGN)
    ref = rc.ConstraintTighteningMPC(PLANT, W, 5, **DESIGN)
    for x in ([2.0, 0.0], [-1.0, 1.2], [0.3, -2.0]):
        a, b = zero.replace().solve(np.array(x)), ref.solve(np.array(x))
        assert a.ok and b.ok
        np.testing.assert_allclose(a.U, b.U, atol=1e-7)
        np.testing.assert_allclose(a.cost, b.cost, rtol=1e-7)


def test_tightening_mpc_learned_cost_against_cvxpy():
    """Constant features with a known estimate: the QP over the learned model, against cvxpy (Clarabel)."""
    cp = pytest.importorskip("cvxpy")
    W = ct_design()
    a_hat = np.array([0.1])
    ctrl = rc.AdaptiveTighteningMPC(PLANT, W, 5, features=lambda x, u: PHI0.reshape(2, 1),
                                    estimator=RLS(1, initial_estimate=a_hat), refinements=0, **DESIGN)
    ref = rc.ConstraintTighteningMPC(PLANT, W, 5, **DESIGN)   # independent tightened sets
    x0 = np.array([2.0, -0.5])
    sol = ctrl.solve(x0)
    N, Qt, R, P = 5, np.eye(2), np.eye(1), rc.dare(A, B, np.eye(2), np.eye(1))
    u = cp.Variable((N, 1))
    xb, xh = [x0], [x0]
    cons = []
    for k in range(N):
        if k:  # xbar_0 = x0 is given
            cons.append(ref.tightened_state_sets[k].A @ xb[k] <= ref.tightened_state_sets[k].b)
        cons.append(ref.tightened_input_sets[k].A @ u[k] <= ref.tightened_input_sets[k].b)
        xb.append(A @ xb[k] + B @ u[k])
        xh.append(A @ xh[k] + B @ u[k] + PHI0 * a_hat[0])
    cons.append(ref.tightened_terminal_set.A @ xb[N] <= ref.tightened_terminal_set.b)
    cost = sum(cp.quad_form(xh[k], Qt) + cp.quad_form(u[k], R) for k in range(N)) + cp.quad_form(xh[N], P)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL)
    np.testing.assert_allclose(sol.U, u.value, atol=1e-5)
    np.testing.assert_allclose(sol.cost, prob.value, rtol=1e-5)


def test_tightening_mpc_learns_and_stays_safe_whatever_the_estimate():
    """RLS converges to a in closed loop; with a deliberately wrong, slow estimator the constraints still hold
    in Monte Carlo (safety does not depend on g_hat), and learning lowers the cost."""
    a = np.array([0.12, 0.6])
    plant, Wtrue = true_plant(a)
    W = ct_design()
    good = rc.AdaptiveTighteningMPC(PLANT, W, 5, features=tightening_features, estimator=RLS(2), **DESIGN)
    x = np.array([2.0, 0.0])
    rng = np.random.default_rng(2)
    for _ in range(25):
        u = good(x)
        x = A @ x + B @ u + features(x) @ a + rng.uniform(-0.01, 0.01, 2)
    np.testing.assert_allclose(good.estimate[0], a[0], atol=0.03)
    wrong = rc.AdaptiveTighteningMPC(PLANT, W, 5, features=tightening_features,
                                     estimator=RLS(2, initial_estimate=[-0.15, -1.0], initial_covariance=1e-8),
                                     **DESIGN)
    x0s = np.array([[2.0, 0.0], [-2.0, 0.5]])
    kw = dict(disturbance=Wtrue, runs=60, mode=["uniform", "vertex"], seed=3, keep="summary")
    runs = {name: rc.monte_carlo(plant, ctrl, x0s, 8, **kw) for name, ctrl in
            (("learned", good.replace()), ("wrong", wrong),
             ("base", rc.ConstraintTighteningMPC(PLANT, W, 5, **DESIGN)))}
    for mc in runs.values():
        assert not mc.failures and all(int(np.sum(c)) == 0 for c in mc.violation_count.values())
    assert np.mean(runs["learned"].cost) < np.mean(runs["base"].cost)


def test_tightening_mpc_bad_inputs():
    W = ct_design()
    with pytest.raises(InvalidParameterError, match="estimator"):
        rc.AdaptiveTighteningMPC(PLANT, W, 5, features=tightening_features, estimator="rls")
    with pytest.raises(DimensionError, match="n_params"):
        rc.AdaptiveTighteningMPC(PLANT, W, 5, features=tightening_features, estimator=RLS(3))
    with pytest.raises(InvalidParameterError, match="failed"):
        rc.AdaptiveTighteningMPC(PLANT, W, 5, features=lambda x: np.eye(2), estimator=RLS(2))
    with pytest.raises(InvalidParameterError, match="refinements"):
        rc.AdaptiveTighteningMPC(PLANT, W, 5, features=tightening_features, estimator=RLS(2), refinements=-1)
