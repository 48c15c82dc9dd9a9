"""DCTubeMPC on a small DC system: feasibility, monotone costs, tube containment, robust Monte Carlo."""

import pickle

import numpy as np
import pytest
import scipy.signal

import recede as rc
from recede.systems import DCDynamics, dc_split, monomials
from support.tolerances import SAFETY

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

# the DC tube's Clarabel is asked for tol_feas = 1e-9 and gaps of 1e-8 (recede.mpc.nonlinear._dc_subproblem): 10x those
TUBE_FEAS = SAFETY * 1e-9
COST_GAP = SAFETY * 1e-8

DT = 0.2
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.0], [DT]])
Q, R = np.eye(2), np.eye(1)
W = rc.Box([-0.003, -0.003], [0.003, 0.003])


def coefficients():
    """phi(x) = x1 x2 - 0.5 x1^2 (indefinite), as monomial coefficients."""
    E = monomials(2, 2)
    c = np.zeros((1, E.shape[0]))
    names = [tuple(e) for e in E]
    c[0, names.index((1, 1))], c[0, names.index((2, 0))] = 1.0, -0.5
    return E, c


@pytest.fixture(scope="module")
def model():
    E, c = coefficients()
    return DCDynamics(A, B, phi=dc_split(E, c), S=np.hstack([np.eye(2), np.zeros((2, 1))]), E=np.array([[0.0], [DT]]))


def true_step(x, u):
    return A @ x + B @ np.atleast_1d(u) + np.array([0.0, DT * (x[0] * x[1] - 0.5 * x[0] ** 2)])


class Plant:
    nx, nu, ny, nv, dt = 2, 1, 2, 0, DT

    def step(self, x, u, w=None, v=None):
        return true_step(x, u) + (0.0 if w is None else w)

    def output(self, x, v=None):
        return np.array(x, dtype=float)


def design(model, **kw):
    K = -scipy.signal.place_poles(A, B, [0.6, 0.9]).gain_matrix
    T = np.linalg.inv(np.linalg.eig(A + B @ K)[1].real)  # box tubes aligned with the closed-loop modes
    P = rc.dlqr(A, B, Q, R)[1]
    options = dict(weights=rc.Weights(x=Q, u=R, terminal=P), gain=K, transform=T,
                   constraints=rc.Constraints(x=([-2.0, -1.0], [2.0, 1.0]), u=(-1.0, 1.0),
                                              terminal_set=rc.Box([-0.2, -0.2], [0.2, 0.2])))
    horizon = kw.pop("horizon", 12)
    options.update(kw)
    return rc.DCTubeMPC(model, horizon, nu=1, **options)


def closed_loop(ctrl, x0, steps, rng=None, w_max=0.0):
    x, results, states = np.array(x0, dtype=float), [], [np.array(x0, dtype=float)]
    for _ in range(steps):
        res = ctrl.solve_tube(x)
        results.append(res)
        assert res.solution.ok, res.solution.message
        w = np.zeros(2) if rng is None else rng.choice([-w_max, w_max], 2) * rng.uniform(0.5, 1.0, 2)
        x = true_step(x, res.solution.u) + w
        states.append(x)
    return results, np.array(states)


@pytest.mark.parametrize("tube", ["box", "simplex"])
def test_nominal_closed_loop_feasible_monotone_and_inside_the_tube(model, tube):
    ctrl = design(model, tube=tube, horizon=10)
    results, states = closed_loop(ctrl, [0.6, 0.0], 8)
    for t, res in enumerate(results):
        # every convexified problem solved; one whose cutting planes stopped early (Clarabel's insufficient
        # progress on round 2, say) is INACCURATE, and the forward pass below still makes its tube exact
        assert all(s in (rc.Status.OPTIMAL, rc.Status.INACCURATE) for s in res.statuses)
        assert res.solution.status is rc.Status.OPTIMAL
        J = np.array(res.costs)
        assert np.all(np.diff(J) <= COST_GAP * (1 + J[:-1]))                 # non-increasing in iterations
        assert res.contains(1, states[t + 1], tol=TUBE_FEAS)                       # the true state is in the tube
        assert res.violation <= 1e-7
        X = res.solution.X                                                    # the nominal plan lies in the tube
        assert all(res.contains(k, X[k], tol=TUBE_FEAS) for k in range(ctrl.horizon + 1))
    J_final = np.array([res.costs[-1] for res in results])
    assert np.all(np.diff(J_final) <= 1e-7 * (1 + J_final[:-1]))              # non-increasing in time
    assert np.abs(states[-1]).max() < np.abs(states[0]).max()


def test_tube_over_approximates_the_reachable_set(model):
    ctrl = design(model, horizon=10)
    res = ctrl.solve_tube(np.array([0.6, 0.0]))
    rng = np.random.default_rng(0)
    U = res.solution.U - res.solution.X[:-1] @ ctrl.K.T   # v_k
    for k in range(1, ctrl.horizon):
        V = res.vertices[k]
        for lam in rng.dirichlet(np.ones(V.shape[0]), 30):    # random points of the cross-section
            x = lam @ V
            assert res.contains(k + 1, true_step(x, ctrl.K @ x + U[k]), tol=TUBE_FEAS)


def test_converged_cost_matches_ipopt_on_the_nominal_nlp(model):
    casadi = pytest.importorskip("casadi")
    N, x0 = 10, np.array([0.6, 0.0])
    ctrl = design(model, horizon=N, max_iterations=40, tolerance=1e-12)
    res = ctrl.solve_tube(x0)
    P = rc.dlqr(A, B, Q, R)[1]
    opti = casadi.Opti()
    X, U = opti.variable(2, N + 1), opti.variable(1, N)
    opti.subject_to(X[:, 0] == x0)
    cost = 0
    for k in range(N):
        x, u = X[:, k], U[:, k]
        nxt = casadi.vertcat(x[0] + DT * x[1], x[1] + DT * u[0] + DT * (x[0] * x[1] - 0.5 * x[0] ** 2))
        opti.subject_to(X[:, k + 1] == nxt)
        opti.subject_to(opti.bounded(-1, u, 1))
        opti.subject_to(opti.bounded(np.array([-2.0, -1.0]), X[:, k + 1], np.array([2.0, 1.0])))
        cost += casadi.sumsqr(x) + casadi.sumsqr(u)
    cost += casadi.mtimes([X[:, N].T, P, X[:, N]])
    opti.subject_to(opti.bounded(-0.2, X[:, N], 0.2))
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-10})
    J_nlp = float(opti.solve().value(cost))
    assert res.costs[-1] == pytest.approx(J_nlp, rel=1e-4)
    assert res.upper[1:].max(axis=0) - res.lower[1:].min(axis=0) is not None  # tube exists
    assert np.max(res.upper - res.lower) < 1e-3                                 # and has collapsed


def test_robust_monte_carlo_has_no_violations_and_the_state_stays_in_the_tube(model):
    ctrl = design(model, disturbance=W, horizon=10)
    rng = np.random.default_rng(1)
    lo, hi = np.array([-2.0, -1.0]), np.array([2.0, 1.0])
    for run in range(4):
        c = ctrl.replace()
        x0 = rng.uniform([-0.4, -0.2], [0.4, 0.2])
        results, states = closed_loop(c, x0, 6, rng, w_max=0.003)
        for t, res in enumerate(results):
            assert res.contains(1, states[t + 1], tol=TUBE_FEAS)
            u = res.solution.u
            assert np.all(np.abs(u) <= 1 + 1e-9)
        assert np.all(states >= lo) and np.all(states <= hi)


def test_controller_protocol(model):
    ctrl = design(model, horizon=8)
    x = np.array([0.3, 0.1])
    sol = ctrl.solve(x)
    assert isinstance(sol, rc.Solution) and sol.ok and sol.u.shape == (1,) and sol.U.shape == (8, 1)
    assert sol.X.shape == (9, 2) and sol.iterations >= 1 and sol.solve_time > 0
    np.testing.assert_allclose(ctrl.replace()(x), sol.u, atol=1e-8)
    np.testing.assert_allclose(pickle.loads(pickle.dumps(ctrl))(x), sol.u, atol=1e-8)
    assert callable(ctrl.reset)
    sim = rc.simulate(Plant(), ctrl.replace(), [0.5, 0.0], 5)
    assert all(s is rc.Status.OPTIMAL for s in sim.status) and np.abs(sim.x[-1]).max() < 0.5
    with pytest.raises(AttributeError):
        ctrl.horizon = 3
    bad = ctrl.replace(horizon=3).solve(np.array([1.9, 0.9]))            # cannot reach X_T in 3 steps
    assert bad.status is rc.Status.INFEASIBLE and not bad.usable
    with pytest.raises(rc.errors.InfeasibleError):
        ctrl.replace(horizon=3)(np.array([1.9, 0.9]))
    fb = ctrl.replace(on_failure="fallback", horizon=8)
    fb(np.array([0.3, 0.1]))
    moved = fb.solve(np.array([1.9, 0.9]))
    assert moved.status in (rc.Status.FALLBACK, rc.Status.OPTIMAL)


def test_invalid_designs_raise(model):
    with pytest.raises(rc.errors.DimensionError):
        rc.DCTubeMPC(model, 5, nu=2)
    with pytest.raises(rc.errors.InvalidParameterError):
        rc.DCTubeMPC(model, 5, nu=1, tube="ellipsoid")
    with pytest.raises(rc.errors.InvalidParameterError):
        rc.DCTubeMPC(model, 5, nu=1, estimator=object())
    with pytest.raises(rc.errors.RecedeError):
        rc.DCTubeMPC(model, 5, nu=1, horizn=3)


def test_a_solve_that_does_not_settle_is_inaccurate_with_a_feasible_tube(model):
    """One convexification cannot show that the cost settled (it needs two): the tube is feasible and
    returned, but the status says the iteration stopped short of its tolerance, and ctrl(x) raises."""
    ctrl = design(model, horizon=10, max_iterations=1)
    res = ctrl.solve_tube(np.array([0.6, 0.0]))
    assert res.solution.status is rc.Status.INACCURATE and "did not settle" in res.solution.message
    assert np.isfinite(res.solution.u).all() and res.violation <= 1e-7
    with pytest.raises(rc.errors.SolverError, match="INACCURATE"):
        ctrl.replace()(np.array([0.6, 0.0]))
    assert design(model, horizon=10).solve_tube(np.array([0.6, 0.0])).solution.ok


def test_protocol_cost_none_constraint_kinds_and_reset_with_the_estimator(model):
    """cost_terms() is None (the tube's min-max cost is not DESIGN.md's form: a report prints "n/a");
    constraint_specs() has X, U as given ("hard") and the tube's X, U, X_T ("tightened"); reset() forgets the
    plan, its rollout, the estimator's set and the last move, so an adaptive loop after it repeats a fresh
    controller's exactly."""
    ctrl = design(model, horizon=6)
    assert ctrl.cost_terms() is None
    specs = {(s.signal, s.kind): s for s in ctrl.constraint_specs()}
    assert set(specs) == {("x", "hard"), ("u", "hard"), ("x", "tightened"), ("u", "tightened"),
                          ("x_N", "tightened")}
    np.testing.assert_array_equal(specs["x", "hard"].lo, [-2.0, -1.0])
    np.testing.assert_array_equal(specs["u", "hard"].hi, [1.0])
    assert [0.5, 0.0] in specs["x", "tightened"].nominal and [2.5, 0.0] not in specs["x", "tightened"].nominal
    assert specs["x_N", "tightened"].set is ctrl.terminal_set

    E, c = coefficients()
    phi = dc_split(E, c)
    S = np.hstack([np.eye(2), np.zeros((2, 1))])
    column = DCDynamics(np.zeros((2, 2)), np.zeros((2, 1)), phi=phi, S=S, E=np.array([[0.0], [DT]]))
    nominal = DCDynamics(A, B, phi=phi, S=S, E=np.array([[0.0], [0.5 * DT]]))
    Theta0 = rc.Box([0.3], [0.7])  # the true step has 1 * DT * phi: theta = 0.5 within Theta0
    adaptive = design(rc.systems.ParametricDC(nominal, [column]), horizon=10, disturbance=W,
                      parameter_set=Theta0, estimator=rc.estimation.SetMembershipEstimator(Theta0, W))
    fresh = adaptive.replace()

    def loop(ctrl):
        x, tubes = np.array([0.3, 0.05]), []
        rng = np.random.default_rng(1)
        for _ in range(4):
            res = ctrl.solve_tube(x)
            assert res.solution.ok, res.solution.message
            tubes.append(res)
            x = true_step(x, res.solution.u) + rng.uniform(-0.003, 0.003, 2)
        return tubes

    first = loop(adaptive)
    width = [float(np.ptp(res.parameter_set.vertices())) for res in first]
    assert width[-1] < width[0]  # the estimator learnt: the reset below has something to forget
    adaptive.reset()
    for a, b, c in zip(loop(adaptive), loop(fresh), first, strict=True):
        np.testing.assert_array_equal(a.solution.U, b.solution.U)
        np.testing.assert_array_equal(a.solution.U, c.solution.U)
        np.testing.assert_array_equal(a.parameter_set.vertices(), b.parameter_set.vertices())
