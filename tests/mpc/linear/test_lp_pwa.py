"""LPMPC with weights inside the norms that are no quadratic form's (NormWeights) and convex PWA stage costs.

The reference is an independent cvxpy formulation with the states as variables, ``cp.norm`` for the norms and
``cp.max`` for the PWA costs; one case is also a hand-built LP for ``scipy.optimize.linprog``. LP optima need not
be unique, so the tests compare optimal costs and check that recede's plan is feasible and attains the cost
under the test's own NumPy cost function.
"""

import itertools
import pickle
import warnings

import cvxpy as cp
import numpy as np
import pytest
from scipy.optimize import linprog

import recede as rc
import recede.mpc.linear._lp as lp_module
from recede.errors import DimensionError, InvalidParameterError, SolverError
from recede.mpc import LPMPC
from support.tolerances import HIGHS_FEAS_TOL, SAFETY

pytestmark = pytest.mark.numerics

TOL = SAFETY * HIGHS_FEAS_TOL  # LPMPC solves with HiGHS at its default feasibility tolerance
TERMS = ("y", "x", "u", "du", "terminal")


# -- the problem in plain NumPy, and its cvxpy reference ------------------------------------------------
class Case:
    """A plant, norm matrices W (m, n) per term, PWA rows (F, g) per term, box constraints, a soft output bound."""

    def __init__(self, A, B, C, N, Nu, p, W, pwa, cons, soft_rho, x0, r, u_prev, u_ref, x_ref):
        self.__dict__.update(locals())
        del self.__dict__["self"]
        self.nx, self.nu = B.shape
        self.ny = C.shape[0]

    def plant(self):
        return rc.LinearSystem(self.A, self.B, self.C, dt=1.0)

    def controller(self, **kw):
        cons = {k: v for k, v in self.cons.items() if k in ("u", "du", "y", "x")}
        if "terminal" in self.cons:
            cons["terminal_set"] = rc.Box(-self.cons["terminal"] * np.ones(self.nx),
                                          self.cons["terminal"] * np.ones(self.nx))
        if self.soft_rho is not None:
            cons["soft"] = {"y": self.soft_rho}
        weights = rc.NormWeights(**{k: v for k, v in self.W.items() if v is not None})
        costs = {k: rc.PWACost(F, g) for k, (F, g) in self.pwa.items()}
        return LPMPC(self.plant(), self.N, norm=self.p, control_horizon=self.Nu, weights=weights, costs=costs,
                     constraints=rc.Constraints(**cons), u_ref=self.u_ref, x_ref=self.x_ref, **kw)

    def solve_kwargs(self):
        tracked = self.W.get("y") is not None or "y" in self.pwa  # r is refused without a term on y
        return {"r": self.r, "u_prev": self.u_prev} if tracked else {"u_prev": self.u_prev}

    def r_rows(self):
        if "r" not in self.solve_kwargs():
            return np.zeros((self.N, self.ny))
        r = np.atleast_2d(np.asarray(self.r, float))
        return np.vstack([r, np.repeat(r[-1:], max(0, self.N - r.shape[0]), axis=0)])[: self.N]

    def rollout(self, U):
        X = [np.asarray(self.x0, float)]
        for k in range(self.N):
            X.append(self.A @ X[-1] + self.B @ U[k])
        X = np.array(X)
        return X, X @ self.C.T

    def errors(self, X, Y, U):
        """Per term, the vectors e it acts on, stage by stage."""
        du = np.diff(np.vstack([self.u_prev, U]), axis=0)
        return {"y": Y[1:] - self.r_rows(), "x": X[1:], "u": U - self.u_ref, "du": du,
                "terminal": (X[self.N] - self.x_ref)[None, :]}

    def cost(self, U, eps):
        X, Y = self.rollout(U)
        norm = (lambda v: np.abs(v).max()) if self.p == "inf" else (lambda v: np.abs(v).sum())
        total = self.soft_rho * eps if self.soft_rho is not None else 0.0
        for name, E in self.errors(X, Y, U).items():
            for e in E:
                if self.W.get(name) is not None:
                    total += norm(self.W[name] @ e)
                if name in self.pwa:
                    F, g = self.pwa[name]
                    total += float(np.max(F @ e + g))
        return total

    def violation(self, U, eps):
        X, Y = self.rollout(U)
        du = np.diff(np.vstack([self.u_prev, U]), axis=0)
        worst = [0.0]
        if self.Nu < self.N:
            worst.append(np.abs(U[self.Nu:] - U[self.Nu - 1]).max())
        for name, values in (("u", U), ("du", du[: self.Nu]), ("y", Y[1:]), ("x", X[1:])):
            if name in self.cons:
                lo, hi = self.cons[name]
                relax = eps if (name == "y" and self.soft_rho is not None) else 0.0
                worst += [np.max(lo - relax - values), np.max(values - hi - relax)]
        if "terminal" in self.cons:
            worst.append(np.abs(X[self.N]).max() - self.cons["terminal"])
        return float(max(worst))

    def reference(self, solver="CLARABEL"):
        """cvxpy's optimal cost (inf if infeasible), with the states as variables."""
        N, Nu = self.N, self.Nu
        x = cp.Variable((N + 1, self.nx))
        free = cp.Variable((Nu, self.nu))
        eps = cp.Variable(nonneg=True)
        u = [free[min(k, Nu - 1)] for k in range(N)]
        con = [x[0] == self.x0] + [x[k + 1] == self.A @ x[k] + self.B @ u[k] for k in range(N)]
        y = [self.C @ x[k] for k in range(N + 1)]
        du = [u[0] - self.u_prev] + [u[k] - u[k - 1] for k in range(1, N)]
        rr = self.r_rows()
        e = {"y": [y[k] - rr[k - 1] for k in range(1, N + 1)], "x": [x[k] for k in range(1, N + 1)],
             "u": [u[k] - self.u_ref for k in range(N)], "du": du, "terminal": [x[N] - self.x_ref]}
        p = "inf" if self.p == "inf" else 1
        obj = self.soft_rho * eps if self.soft_rho is not None else 0.0
        if self.soft_rho is None:
            con.append(eps == 0)
        for name, items in e.items():
            for item in items:
                if self.W.get(name) is not None:
                    obj += cp.norm(self.W[name] @ item, p)
                if name in self.pwa:
                    F, g = self.pwa[name]
                    obj += cp.max(F @ item + g)
        for name, items, ks in (("u", u, range(N)), ("du", du, range(Nu)), ("y", y, range(1, N + 1)),
                                ("x", [x[k] for k in range(N + 1)], range(1, N + 1))):
            if name in self.cons:
                lo, hi = self.cons[name]
                relax = eps if (name == "y" and self.soft_rho is not None) else 0.0
                con += [items[k] >= lo - relax for k in ks] + [items[k] <= hi + relax for k in ks]
        if "terminal" in self.cons:
            con.append(cp.abs(x[N]) <= self.cons["terminal"])
        prob = cp.Problem(cp.Minimize(obj), con)
        with warnings.catch_warnings():  # cvxpy's bound propagation computes 0 * inf internally
            warnings.simplefilter("ignore", RuntimeWarning)
            prob.solve(solver=solver)
        if prob.status in ("infeasible", "infeasible_inaccurate"):
            return np.inf
        assert prob.status == "optimal", prob.status
        return float(prob.value)


def bounded_rows(rng, m, n):
    """m random rows, then their negated sum: 0 is in the convex hull, so max_j (F_j e + g_j) is bounded below."""
    F = rng.standard_normal((m, n))
    return np.vstack([F, -F.sum(axis=0)]), rng.standard_normal(m + 1) * 0.3


def random_case(seed, *, norms=True, pwa=True):
    rng = np.random.default_rng(seed)
    nx, nu, ny = int(rng.integers(2, 4)), int(rng.integers(1, 3)), int(rng.integers(1, 3))
    A = rng.standard_normal((nx, nx))
    A *= 1.05 / max(abs(np.linalg.eigvals(A)))
    B, C = rng.standard_normal((nx, nu)), rng.standard_normal((ny, nx))
    N = int(rng.integers(3, 7))
    Nu = N if seed % 3 else int(rng.integers(1, N))
    sizes = {"y": ny, "x": nx, "u": nu, "du": nu, "terminal": nx}
    W = {}
    for name, n in sizes.items():  # non-square (m != n), non-symmetric, indefinite where square
        if norms and rng.random() < 0.7:
            m = n + int(rng.integers(-1, 3)) if n > 1 else int(rng.integers(1, 4))
            W[name] = rng.standard_normal((max(m, 1), n))
    pieces = {}
    for name, n in sizes.items():
        if pwa and rng.random() < 0.5:
            pieces[name] = bounded_rows(rng, int(rng.integers(1, 4)), n)
    if pwa and not pieces:
        pieces["y"] = bounded_rows(rng, 2, ny)
    cons = {"u": (-1.0 - rng.random(nu), 1.0 + rng.random(nu))}
    if seed % 2:
        cons["du"] = (-0.8 * np.ones(nu), 0.8 * np.ones(nu))
    if seed % 4 == 1:
        cons["y"] = (-1.5 * np.ones(ny), 1.5 * np.ones(ny))
    if seed % 5 == 2:
        cons["terminal"] = 2.0 + rng.random()
    soft = 50.0 if "y" in cons and seed % 3 == 0 else None
    r = rng.standard_normal(ny) if seed % 2 else rng.standard_normal((2, ny))
    u_ref = 0.1 * rng.standard_normal(nu) if seed % 4 == 2 else np.zeros(nu)
    x_ref = 0.1 * rng.standard_normal(nx) if seed % 4 == 3 else np.zeros(nx)
    return Case(A, B, C, N, Nu, "inf" if seed % 2 == 0 else 1, W, pieces, cons, soft, 0.5 * rng.standard_normal(nx),
                r, 0.3 * rng.standard_normal(nu), u_ref, x_ref)


def check_against_reference(case, ctrl=None):
    ctrl = case.controller() if ctrl is None else ctrl
    sol = ctrl.solve(case.x0, **case.solve_kwargs())
    ref = case.reference()
    if not np.isfinite(ref):
        assert sol.status is rc.Status.INFEASIBLE
        return sol, ref
    assert sol.ok, sol
    scale = max(1.0, abs(ref))
    assert abs(sol.cost - ref) <= TOL * scale
    assert case.violation(sol.U, sol.slack) <= TOL * scale
    assert abs(case.cost(sol.U, sol.slack) - ref) <= TOL * scale  # the plan attains the optimum
    return sol, ref


# -- cross-checks against cvxpy -------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(12))
def test_non_square_and_non_symmetric_weights_match_cvxpy(seed):
    check_against_reference(random_case(seed, pwa=False))


def test_the_weight_cases_cover_non_square_non_symmetric_and_indefinite():
    shapes = [W for seed in range(12) for W in random_case(seed, pwa=False).W.values()]
    assert any(W.shape[0] > W.shape[1] for W in shapes) and any(W.shape[0] < W.shape[1] for W in shapes)
    square = [W for W in shapes if W.shape[0] == W.shape[1] and W.shape[0] > 1]
    assert any(not np.allclose(W, W.T) for W in square)
    assert any(np.linalg.eigvalsh(0.5 * (W + W.T)).min() < 0 for W in square)


@pytest.mark.parametrize("seed", range(16))
def test_pwa_costs_with_norm_terms_match_cvxpy(seed):
    case = random_case(100 + seed)
    check_against_reference(case)


def test_the_pwa_cases_cover_every_term_both_norms_blocking_soft_and_terminal():
    cases = [random_case(100 + seed) for seed in range(16)]
    assert {name for c in cases for name in c.pwa} == set(TERMS)
    assert {c.p for c in cases} == {"inf", 1}
    assert any(c.Nu < c.N for c in cases) and any(c.soft_rho for c in cases) and any("terminal" in c.cons
                                                                                      for c in cases)
    assert any(np.atleast_2d(c.r).shape[0] > 1 for c in cases)  # a reference preview


@pytest.mark.parametrize("seed", range(4))
def test_pwa_costs_alone_match_cvxpy(seed):
    case = random_case(200 + seed, norms=False)
    assert not case.W
    check_against_reference(case)


def test_repeated_solves_agree_with_fresh_controllers_and_cvxpy():
    case = random_case(103)
    ctrl = case.controller()
    rng = np.random.default_rng(5)
    for _ in range(4):  # warm-started solves at new states
        case.x0 = 0.5 * rng.standard_normal(case.nx)
        sol, ref = check_against_reference(case, ctrl)
        fresh = ctrl.replace().solve(case.x0, **case.solve_kwargs())
        if np.isfinite(ref):
            assert abs(fresh.cost - sol.cost) <= TOL * max(1.0, abs(ref))


# -- the norms are PWA costs: the same optimum by both routes ------------------------------------------------
def inf_norm_rows(W):
    return np.vstack([W, -W]), np.zeros(2 * W.shape[0])


def one_norm_rows(W):
    signs = np.array(list(itertools.product((1.0, -1.0), repeat=W.shape[0])))
    return signs @ W, np.zeros(signs.shape[0])


@pytest.mark.parametrize("norm", ["inf", 1])
@pytest.mark.parametrize("seed", range(6))
def test_pwa_rows_of_a_norm_give_the_norm_optimum(norm, seed):
    case = random_case(300 + seed, pwa=False)
    case.p = norm
    by_norm = case.controller().solve(case.x0, **case.solve_kwargs())
    rows = inf_norm_rows if norm == "inf" else one_norm_rows
    as_pwa = {name: rows(W) for name, W in case.W.items()}
    weights, case.W = case.W, {}
    case.pwa = as_pwa
    by_pwa = case.controller().solve(case.x0, **case.solve_kwargs())
    assert by_norm.status is by_pwa.status
    if by_norm.ok:
        # both LPs hold HiGHS' feasibility tolerance: their optima agree to that times the cost's scale
        assert abs(by_norm.cost - by_pwa.cost) <= TOL * max(1.0, abs(by_norm.cost))
        case.W, case.pwa = weights, {}
        assert abs(case.cost(by_pwa.U, by_pwa.slack) - by_norm.cost) <= TOL * max(1.0, abs(by_norm.cost))


def test_a_square_norm_weights_matrix_equals_the_same_weights():
    case = random_case(7, pwa=False)
    plant = case.plant()
    M = np.array([[2.0, 0.5], [0.5, 1.0]])[: case.nu, : case.nu]
    kw = dict(constraints=rc.Constraints(u=(-1, 1)), norm=1)
    a = LPMPC(plant, case.N, weights=rc.Weights(y=1.0, u=M, du=0.3), **kw).solve(case.x0, r=case.r, u_prev=case.u_prev)
    b = LPMPC(plant, case.N, weights=rc.NormWeights(y=1.0, u=M, du=0.3), **kw).solve(case.x0, r=case.r,
                                                                                     u_prev=case.u_prev)
    assert abs(a.cost - b.cost) <= TOL * max(1.0, abs(a.cost))


# -- a second independent route: scipy's linprog on a hand-built LP -----------------------------------------
def test_dead_zone_tracking_cost_matches_a_hand_built_linprog():
    # double integrator, N = 4: the dead zone max(|y_k - r| - 0.2, 0) on y, the (2, 1) matrix [1; 2] on du inside
    # the inf-norm (||[1; 2] du_k||_inf), |u| <= 0.5
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]])
    N, x0, r, u_prev = 4, np.array([1.0, 0.0]), 0.3, 0.1
    F, g = np.array([[1.0], [-1.0], [0.0]]), np.array([-0.2, -0.2, 0.0])
    Wdu = np.array([[1.0], [2.0]])
    ctrl = LPMPC(rc.LinearSystem(A, B, C, dt=1.0), N, weights=rc.NormWeights(du=Wdu),
                 costs={"y": rc.PWACost(F, g)}, constraints=rc.Constraints(u=(-0.5, 0.5)))
    sol = ctrl.solve(x0, r=[r], u_prev=[u_prev])
    # variables: u_0..u_3, s_1..s_4 (the dead zone), t_0..t_3 (the inf-norm of Wdu du_k)
    n = 3 * N
    c = np.concatenate([np.zeros(N), np.ones(2 * N)])
    rows, rhs = [], []
    for k in range(1, N + 1):  # y_k = C A^k x0 + sum_j C A^(k-1-j) B u_j
        Gy = np.zeros(n)
        for j in range(k):
            Gy[j] = (C @ np.linalg.matrix_power(A, k - 1 - j) @ B)[0, 0]
        free = (C @ np.linalg.matrix_power(A, k) @ x0)[0]
        for Fj, gj in zip(F[:, 0], g):  # Fj (y_k - r) + gj <= s_k
            row = Fj * Gy
            row[N + k - 1] = -1.0
            rows.append(row)
            rhs.append(-(Fj * (free - r) + gj))
    for k in range(N):
        for w in Wdu[:, 0]:
            for sign in (1.0, -1.0):  # sign * w * (u_k - u_{k-1}) <= t_k
                row = np.zeros(n)
                row[k] = sign * w
                if k:
                    row[k - 1] = -sign * w
                row[2 * N + k] = -1.0
                rows.append(row)
                rhs.append(sign * w * u_prev if k == 0 else 0.0)
    bounds = [(-0.5, 0.5)] * N + [(None, None)] * N + [(0, None)] * N
    ref = linprog(c, A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    assert ref.status == 0 and sol.ok
    assert abs(sol.cost - ref.fun) <= TOL * max(1.0, abs(ref.fun))
    assert ref.fun > 0.1  # the dead zone is left, the cost is not trivially zero


# -- boundedness: decided once, named, never a number -------------------------------------------------------
def integrator():
    return rc.LinearSystem([[1.0]], [[1.0]], [[1.0]], dt=1.0)


def test_a_linear_cost_on_a_free_signal_is_refused_naming_the_term():
    with pytest.raises(InvalidParameterError, match=r"unbounded below.*'u'.*convex hull"):
        LPMPC(integrator(), 4, costs={"u": rc.PWACost([[1.0]])})
    with pytest.raises(InvalidParameterError, match=r"unbounded below.*'y'"):
        LPMPC(integrator(), 4, weights=rc.Weights(u=0.1), costs={"y": rc.PWACost([[-1.0], [-2.0]])})


def test_a_linear_cost_bounded_by_the_constraints_is_solved_at_the_bound():
    ctrl = LPMPC(integrator(), 4, costs={"u": rc.PWACost([[1.0]], [0.5])}, constraints=rc.Constraints(u=(-0.7, 1.0)))
    sol = ctrl.solve([0.3])
    assert sol.ok
    np.testing.assert_allclose(sol.U[:, 0], -0.7, atol=TOL)
    assert abs(sol.cost - 4 * (-0.7 + 0.5)) <= TOL  # negative costs are fine
    # y free but reached through bounded inputs over a finite horizon: bounded
    ctrl = LPMPC(integrator(), 3, costs={"y": rc.PWACost([[-1.0]])}, constraints=rc.Constraints(u=(-1.0, 1.0)))
    sol = ctrl.solve([0.0], r=[0.0])
    assert sol.ok and abs(sol.cost - (-(1 + 2 + 3))) <= TOL


@pytest.mark.parametrize("rho, bounded", [(5.0, True), (2.0, False)])
def test_a_soft_bound_holds_a_linear_cost_only_with_a_large_enough_penalty(rho, bounded):
    # sum_{k=1..3} -y_k with y_k <= 1 + eps and rho * eps: a ray eps -> inf gains 3 eps and costs rho eps
    kw = dict(costs={"y": rc.PWACost([[-1.0]])}, constraints=rc.Constraints(y=(-np.inf, 1.0), soft={"y": rho}))
    if not bounded:
        with pytest.raises(InvalidParameterError, match="unbounded below"):
            LPMPC(integrator(), 3, **kw)
        return
    sol = LPMPC(integrator(), 3, **kw).solve([0.0], r=[0.0])
    assert sol.ok and abs(sol.cost - (-3.0)) <= TOL and sol.slack <= TOL


def test_an_unbounded_lp_that_got_past_the_check_reports_unbounded(monkeypatch):
    # the check decides exactly (the recession cone does not depend on theta); without it HiGHS' answer shows
    monkeypatch.setattr(lp_module, "_check_bounded", lambda *args: None)
    ctrl = LPMPC(integrator(), 4, costs={"u": rc.PWACost([[1.0]])})
    sol = ctrl.solve([0.0])
    assert sol.status is rc.Status.UNBOUNDED and not sol.usable and np.isnan(sol.u).all()
    with pytest.raises(SolverError, match="UNBOUNDED"):
        ctrl([0.0])


# -- closed loops --------------------------------------------------------------------------------------------
def test_closed_loops_stay_within_the_constraints_and_each_step_is_optimal():
    plant = rc.LinearSystem.from_continuous(np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([[0.0], [1.0]]),
                                            np.array([[1.0, 0.0], [0.0, 1.0]]), dt=0.5)
    dead_zone = rc.PWACost([[1.0, 0.0], [-1.0, 0.0], [0.0, 0.0]], [-0.05, -0.05, 0.0])  # on y1 only
    cons = rc.Constraints(u=(-0.6, 0.6), du=(-0.3, 0.3), y=([-2.0, -0.4], [2.0, 0.4]))
    ctrls = {
        "pwa": LPMPC(plant, 8, control_horizon=4, weights=rc.NormWeights(du=[[1.0], [0.5]]),
                     costs={"y": dead_zone}, constraints=cons),
        "non-square": LPMPC(plant, 8, norm=1, weights=rc.NormWeights(y=[[1.0, 0.5]], du=0.2), constraints=cons),
    }
    for name, ctrl in ctrls.items():
        result = rc.simulate(plant, ctrl, [0.0, 0.0], steps=30, r=[0.5, 0.0])
        assert all(s is rc.Status.OPTIMAL for s in result.status), name
        lo, hi = np.array([-2.0, -0.4]), np.array([2.0, 0.4])
        assert np.all(result.u >= -0.6 - TOL) and np.all(result.u <= 0.6 + TOL)
        du = np.diff(np.vstack([np.zeros(1), result.u]), axis=0)
        assert np.all(np.abs(du) <= 0.3 + TOL)
        assert np.all(result.y[1:] >= lo - TOL) and np.all(result.y[1:] <= hi + TOL)
        assert abs(result.y[-1, 0] - 0.5) <= 0.05 + 1e-3  # inside the dead zone (or at the weighted target)
    # every fifth step of the PWA loop again, by cvxpy
    ctrl, x, u = ctrls["pwa"], np.zeros(2), np.zeros(1)
    for t in range(20):
        sol = ctrl.solve(x, r=[0.5, 0.0], u_prev=u)
        if t % 5 == 0:
            case = Case(plant.A, plant.B, plant.C, 8, 4, "inf", {"du": np.array([[1.0], [0.5]])},
                        {"y": (dead_zone.F, dead_zone.g)},
                        {"u": (-0.6, 0.6), "du": (-0.3, 0.3), "y": (np.array([-2.0, -0.4]), np.array([2.0, 0.4]))},
                        None, x, np.array([0.5, 0.0]), u, np.zeros(1), np.zeros(2))
            ref = case.reference()
            assert abs(sol.cost - ref) <= TOL * max(1.0, abs(ref))
        u = sol.u
        x = plant.A @ x + plant.B @ u


# -- what the rest of recede reads ------------------------------------------------------------------------
def test_cost_terms_give_the_norm_matrices_or_none_with_pwa_costs():
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], np.eye(2), dt=1.0)
    Wy = np.array([[1.0, -1.0]])
    ctrl = LPMPC(plant, 5, norm=1, weights=rc.NormWeights(y=Wy, u=0.5), constraints=rc.Constraints(u=1.0))
    terms = ctrl.cost_terms()
    assert terms.kind == "1-norm" and set(terms.weights) == {"Qy", "Ru"}
    np.testing.assert_array_equal(terms.weights["Qy"], Wy)
    np.testing.assert_array_equal(ctrl.Qy, Wy)
    assert ctrl.weights is ctrl.params["weights"]
    # the closed-loop cost of simulate is the controller's own: sum_t ||Wy (y_{t+1} - r)||_1 + ||0.5 u_t||_1
    result = rc.simulate(plant, ctrl, [1.0, 0.0], steps=12, r=[0.0, 0.0])
    metrics = result.metrics()
    expected = np.abs(result.y[1:] @ Wy.T).sum() + np.abs(0.5 * result.u).sum()
    assert abs(metrics["cost"]["total"] - expected) <= 1e-9 * max(1.0, expected)
    assert metrics["tracking"]["y1"]["weighted"] and metrics["tracking"]["y2"]["weighted"]
    only_first = LPMPC(plant, 5, weights=rc.NormWeights(y=[[1.0, 0.0], [2.0, 0.0], [0.5, 0.0]]),
                       constraints=rc.Constraints(u=1.0))
    tracking = rc.simulate(plant, only_first, [1.0, 0.0], steps=3, r=[0.0, 0.0]).metrics()["tracking"]
    assert tracking["y1"]["weighted"] and not tracking["y2"]["weighted"]
    with_pwa = ctrl.replace(costs={"u": rc.PWACost([[1.0], [-1.0]])})
    assert with_pwa.cost_terms() is None
    assert rc.simulate(plant, with_pwa, [1.0, 0.0], steps=3, r=[0.0, 0.0]).metrics()["cost"] is None


def test_review_reads_norm_weight_columns_and_refuses_a_pwa_cost():
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], np.eye(2), dt=1.0)
    limits = rc.Constraints(u=(-1.0, 1.0), y=([-100.0, -1.0], [100.0, 1.0]))
    # ||W e||_inf with W = [[1e-6, 1e-6]] (1, 2): a unit of y1 or y2 alone costs 1e-6 (its column's inf-norm),
    # times the half-ranges 100 and 1: 1e-4 and 1e-6; du's weight 100 is unscaled (no du bounds): a ratio of 1e8
    ctrl = LPMPC(plant, 5, weights=rc.NormWeights(y=[[1e-6, 1e-6]], du=100.0), constraints=limits)
    scales = [f for f in rc.mpc.review(ctrl, warn=False) if f.check == "weight_scales"]
    assert len(scales) == 1 and abs(scales[0].value - 1e8) <= 1e-9 * 1e8
    assert "Qy[:,1] (its inf-norm 1e-06) on y2" in scales[0].message
    below = ctrl.replace(weights=rc.NormWeights(y=[[1e-6, 1e-6]], du=1.0))  # a ratio of 1e6, below 1e7
    assert not [f for f in rc.mpc.review(below, warn=False) if f.check == "weight_scales"]
    pwa = ctrl.replace(costs={"u": rc.PWACost([[1.0], [-1.0]])})
    with pytest.raises(InvalidParameterError, match=r"cost_terms\(\) is None"):
        rc.mpc.review(pwa, warn=False)


def test_pickling_replace_and_repr_keep_the_costs():
    ctrl = LPMPC(integrator(), 4, weights=rc.NormWeights(du=[[1.0], [2.0]]),
                 costs={"y": rc.PWACost([[1.0], [-1.0]], [0.0, -0.1])}, constraints=rc.Constraints(u=1.0))
    again = pickle.loads(pickle.dumps(ctrl))
    a, b = ctrl.solve([0.5], r=[0.0], u_prev=[0.0]), again.solve([0.5], r=[0.0], u_prev=[0.0])
    assert a.ok and b.ok and abs(a.cost - b.cost) <= TOL
    assert "costs=['y']" in repr(ctrl) and list(ctrl.costs) == ["y"]
    with pytest.raises(TypeError):
        ctrl.costs["u"] = rc.PWACost([[1.0]])  # a read-only mapping
    assert ctrl.replace(costs=None).costs == {}


# -- errors ---------------------------------------------------------------------------------------------------
def test_errors_name_the_term_and_what_was_expected():
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)
    with pytest.raises(DimensionError, match=r"NormWeights\.y must have ny=1 columns .*tracking error.*\(2, 2\)"):
        LPMPC(plant, 3, weights=rc.NormWeights(y=np.eye(2)))
    with pytest.raises(DimensionError, match=r"NormWeights\.terminal as a vector is a diagonal of nx=2 entries"):
        LPMPC(plant, 3, weights=rc.NormWeights(terminal=[1.0, 2.0, 3.0]))
    with pytest.raises(DimensionError, match=r"costs\['u'\] of LPMPC must have F with nu=1 columns.*\(2, 2\)"):
        LPMPC(plant, 3, costs={"u": rc.PWACost(np.eye(2))})
    with pytest.raises(InvalidParameterError, match=r"takes the terms .*got 'dU'. Did you mean 'du'"):
        LPMPC(plant, 3, costs={"dU": rc.PWACost([[1.0]])})
    with pytest.raises(InvalidParameterError, match=r"costs\['y'\] of LPMPC must be a PWACost"):
        LPMPC(plant, 3, costs={"y": ([[1.0]], [0.0])})
    with pytest.raises(InvalidParameterError, match=r"'costs' parameter of LPMPC must be a mapping"):
        LPMPC(plant, 3, costs=[rc.PWACost([[1.0]])])
    with pytest.raises(InvalidParameterError, match=r"'weights' parameter of LPMPC must be a Weights or a NormWeights"):
        LPMPC(plant, 3, weights={"y": 1.0})


def test_the_quadratic_controllers_keep_refusing_what_is_not_a_quadratic_weight():
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)
    with pytest.raises(InvalidParameterError, match=r"'weights' parameter of LinearMPC must be a Weights"):
        rc.LinearMPC(plant, 3, weights=rc.NormWeights(y=1.0))
    with pytest.raises(InvalidParameterError, match="symmetric"):
        rc.Weights(y=[[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(InvalidParameterError, match="square"):
        rc.Weights(y=[[1.0, 2.0]])
    with pytest.raises(InvalidParameterError, match="positive semidefinite"):
        rc.LPMPC(plant, 3, weights=rc.Weights(y=-1.0))  # a Weights stays a quadratic-form weight in LPMPC too
