"""LPMPC: 1-/inf-norm MPC as an LP, checked against an independent cvxpy formulation.

The reference below builds DESIGN.md's constraints with explicit state variables and the cost
``sum_k ||W e_k||_p`` with ``cp.norm``; it shares no code with recede. LP optima need not be unique,
so the tests compare optimal costs and check that recede's plan is feasible and attains the cost
under the test's own NumPy cost function.
"""

import warnings

import cvxpy as cp
import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InfeasibleError, InvalidParameterError
from recede.mpc import LPMPC
from support.tolerances import HIGHS_FEAS_TOL, SAFETY

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

TOL = SAFETY * HIGHS_FEAS_TOL  # LPMPC solves with HiGHS at its default feasibility tolerance


# -- independent reference --------------------------------------------------------------------------
def _diag(w, n):
    if w is None:
        return np.zeros((n, n))
    w = np.asarray(w, dtype=float)
    return w * np.eye(n) if w.ndim == 0 else (np.diag(w) if w.ndim == 1 else w)


def _pair(c, n):
    if c is None:
        return np.full(n, -np.inf), np.full(n, np.inf)
    lo, hi = c
    return np.broadcast_to(np.asarray(lo, float), (n,)), np.broadcast_to(np.asarray(hi, float), (n,))


class Case:
    """Plant, weights and constraints in plain NumPy (the same data goes to LPMPC)."""

    def __init__(self, A, B, C, Bv, Dv, N, Nu, p, W, cons, soft, rho, x0, r, u_prev, v, u_ref, x_ref):
        self.__dict__.update(locals())
        del self.__dict__["self"]
        self.nx, self.nu = B.shape
        self.ny, self.nv = C.shape[0], Bv.shape[1]

    def plant(self):
        return rc.LinearSystem(self.A, self.B, self.C, dt=1.0, Bv=self.Bv if self.nv else None,
                               Dv=self.Dv if self.nv else None)

    def controller(self, **kw):
        cons = {}
        for name in ("u", "du", "y", "x"):
            value = self.cons.get(name)
            if isinstance(value, tuple) and len(value) == 3:  # ("poly", G, g)
                cons[name] = rc.Polytope(value[1], value[2])
            elif value is not None:
                cons[name] = value
        if "terminal" in self.cons:
            cons["terminal_set"] = rc.Polytope(*self.cons["terminal"])
        if self.soft:
            cons["soft"] = {k: ({"rho": self.rho, "v_min": vm[0], "v_max": vm[1]}) for k, vm in self.soft.items()}
        W = self.W
        return LPMPC(self.plant(), self.N, norm=self.p, control_horizon=self.Nu,
                     weights=rc.Weights(y=W["y"], x=W["x"], u=W["u"], du=W["du"], terminal=W["P"]),
                     constraints=rc.Constraints(**cons), u_ref=self.u_ref, x_ref=self.x_ref, **kw)

    def solve_kwargs(self):
        kw = {"u_prev": self.u_prev}
        if self.W["y"] is not None:
            kw["r"] = self.r
        if self.nv:
            kw["v"] = self.v
        return kw

    # the problem, in terms of a plan U (N, nu) and slack eps
    def rollout(self, U):
        X = [np.asarray(self.x0, float)]
        for k in range(self.N):
            X.append(self.A @ X[-1] + self.B @ U[k] + (self.Bv @ self.v if self.nv else 0.0))
        X = np.array(X)
        Y = X @ self.C.T + (self.Dv @ self.v if self.nv else 0.0)
        return X, Y

    def mats(self):
        W = self.W
        return (_diag(W["y"], self.ny), _diag(W["x"], self.nx), _diag(W["u"], self.nu),
                _diag(W["du"], self.nu), _diag(W["P"], self.nx))

    def cost(self, U, eps):
        X, Y = self.rollout(U)
        Qy, Qx, Ru, Rdu, P = self.mats()
        nrm = (lambda e: np.abs(e).max()) if self.p == "inf" else (lambda e: np.abs(e).sum())
        total = self.rho * eps if self.soft else 0.0
        rr = self.r_rows()
        for k in range(1, self.N + 1):
            total += nrm(Qy @ (Y[k] - rr[k - 1])) + nrm(Qx @ X[k])
        prev = self.u_prev
        for k in range(self.N):
            total += nrm(Ru @ (U[k] - self.u_ref)) + nrm(Rdu @ (U[k] - prev))
            prev = U[k]
        return total + nrm(P @ (X[self.N] - self.x_ref))

    def r_rows(self):
        r = np.atleast_2d(np.asarray(self.r, float))
        return np.vstack([r, np.repeat(r[-1:], max(0, self.N - r.shape[0]), axis=0)])[: self.N]

    def violation(self, U, eps):
        """Largest constraint violation of plan U with slack eps (<= 0 when feasible)."""
        X, Y = self.rollout(U)
        worst = [-eps] if self.soft else [abs(eps)]
        if self.Nu < self.N:
            worst.append(np.abs(U[self.Nu:] - U[self.Nu - 1]).max())
        dU = np.diff(np.vstack([self.u_prev, U]), axis=0)
        series = {"u": U, "du": dU[: self.Nu], "y": Y[1:], "x": X[1:]}
        for name, values in series.items():
            c = self.cons.get(name)
            if c is None:
                continue
            soft = self.soft.get(name)
            if isinstance(c, tuple) and len(c) == 3:
                relax = eps if soft else 0.0
                worst.append((values @ c[1].T - c[2] - relax).max())
            else:
                lo, hi = _pair(c, values.shape[1])
                vmin, vmax = (np.broadcast_to(soft[0], lo.shape), np.broadcast_to(soft[1], hi.shape)) if soft \
                    else (np.zeros_like(lo), np.zeros_like(hi))
                fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
                worst.append(np.max(np.where(fin_lo, lo - eps * vmin - values, -np.inf)))
                worst.append(np.max(np.where(fin_hi, values - hi - eps * vmax, -np.inf)))
        if "terminal" in self.cons:
            Af, bf = self.cons["terminal"]
            worst.append((Af @ X[self.N] - bf).max())
        return float(max(worst))

    def reference(self, solver="HIGHS"):
        """cvxpy's optimal cost (inf if infeasible), with states as variables."""
        N, Nu, nx, nu = self.N, self.Nu, self.nx, self.nu
        x = cp.Variable((N + 1, nx))
        free = cp.Variable((Nu, nu))
        eps = cp.Variable(nonneg=True)
        rows = [free[min(k, Nu - 1)] for k in range(N)]
        vx = self.Bv @ self.v if self.nv else np.zeros(nx)
        vy = self.Dv @ self.v if self.nv else np.zeros(self.ny)
        con = [x[0] == self.x0] + [x[k + 1] == self.A @ x[k] + self.B @ rows[k] + vx for k in range(N)]
        if not self.soft:
            con.append(eps == 0)
        y = [self.C @ x[k] + vy for k in range(N + 1)]
        Qy, Qx, Ru, Rdu, P = self.mats()
        p = "inf" if self.p == "inf" else 1
        rr = self.r_rows()
        obj = self.rho * eps if self.soft else 0
        for k in range(1, N + 1):
            if np.any(Qy):
                obj += cp.norm(Qy @ (y[k] - rr[k - 1]), p)
            if np.any(Qx):
                obj += cp.norm(Qx @ x[k], p)
        du = [rows[0] - self.u_prev] + [rows[k] - rows[k - 1] for k in range(1, N)]
        for k in range(N):
            if np.any(Ru):
                obj += cp.norm(Ru @ (rows[k] - self.u_ref), p)
            if np.any(Rdu):
                obj += cp.norm(Rdu @ du[k], p)
        if np.any(P):
            obj += cp.norm(P @ (x[N] - self.x_ref), p)
        series = {"u": (rows, range(N)), "du": (du, range(Nu)), "y": (y, range(1, N + 1)),
                  "x": ([x[k] for k in range(N + 1)], range(1, N + 1))}
        for name, (vals, ks) in series.items():
            c = self.cons.get(name)
            if c is None:
                continue
            soft = self.soft.get(name)
            for k in ks:
                if isinstance(c, tuple) and len(c) == 3:
                    con.append(c[1] @ vals[k] <= c[2] + (eps if soft else 0))
                else:
                    lo, hi = _pair(c, vals[k].shape[0])
                    for i in range(lo.shape[0]):
                        if np.isfinite(lo[i]):
                            con.append(vals[k][i] >= lo[i] - (eps * soft[0][i] if soft and soft[0][i] else 0))
                        if np.isfinite(hi[i]):
                            con.append(vals[k][i] <= hi[i] + (eps * soft[1][i] if soft and soft[1][i] else 0))
        if "terminal" in self.cons:
            Af, bf = self.cons["terminal"]
            con.append(Af @ x[N] <= bf)
        prob = cp.Problem(cp.Minimize(obj), con)
        with warnings.catch_warnings():  # cvxpy's bound propagation computes 0 * inf internally
            warnings.simplefilter("ignore", RuntimeWarning)
            prob.solve(solver=solver)
        if prob.status in ("infeasible", "infeasible_inaccurate"):
            return np.inf
        assert prob.status == "optimal", prob.status
        return float(prob.value)


# -- random cases covering every constraint kind -----------------------------------------------------
KINDS = ["u", "du", "y", "x", "poly_u", "poly_du", "poly_y", "poly_x", "terminal", "soft_y", "soft_x"]


def random_case(seed, p):
    rng = np.random.default_rng(seed)
    nx, nu, ny = int(rng.integers(2, 4)), int(rng.integers(1, 3)), int(rng.integers(1, 3))
    nv = int(seed % 3 == 0)
    A = rng.standard_normal((nx, nx))
    A *= 1.05 / max(abs(np.linalg.eigvals(A)))
    B, C = rng.standard_normal((nx, nu)), rng.standard_normal((ny, nx))
    Bv, Dv = rng.standard_normal((nx, nv)), rng.standard_normal((ny, nv))
    N = int(rng.integers(3, 7))
    Nu = N if seed % 4 else int(rng.integers(1, N + 1))
    mat = lambda n: (rng.random(n) + 0.2) if rng.random() < 0.6 else (  # noqa: E731
        lambda M: M @ M.T + 0.1 * np.eye(n))(rng.standard_normal((n, n)))
    W = {"y": mat(ny), "x": mat(nx) if rng.random() < 0.6 else None, "u": mat(nu) if rng.random() < 0.7 else None,
         "du": mat(nu) if rng.random() < 0.6 else None, "P": np.diag(rng.random(nx) + 0.5)}
    chosen = {k for k in KINDS if rng.random() < 0.35} | {KINDS[seed % len(KINDS)]}
    cons = {}

    def box(n, scale):
        lo, hi = -scale * (rng.random(n) + 0.5), scale * (rng.random(n) + 0.5)
        return lo, hi

    def poly(n, scale):
        G = rng.standard_normal((2 * n + 1, n))
        return ("poly", G, scale * (rng.random(2 * n + 1) + 0.5))

    for name, n, scale in (("u", nu, 1.0), ("du", nu, 0.6), ("y", ny, 2.0), ("x", nx, 2.5)):
        if f"poly_{name}" in chosen:
            cons[name] = poly(n, scale)
        elif name in chosen:
            cons[name] = box(n, scale)
    if "terminal" in chosen:
        Af = np.vstack([np.eye(nx), -np.eye(nx)])
        cons["terminal"] = (Af, np.full(2 * nx, 1.5 + rng.random()))
    soft = {}
    for name, n in (("y", ny), ("x", nx)):
        if f"soft_{name}" in chosen:
            cons.setdefault(name, box(n, 0.5))
            vmin, vmax = rng.random(n) + 0.5, rng.random(n) + 0.5
            if not (isinstance(cons[name], tuple) and len(cons[name]) == 3):
                vmin[0] = 0.0  # one side kept hard
            soft[name] = (vmin, vmax)
    r = rng.standard_normal(ny) if seed % 2 else rng.standard_normal((2, ny))
    x0 = 0.5 * rng.standard_normal(nx)
    u_prev = 0.3 * rng.standard_normal(nu)
    v = 0.2 * rng.standard_normal(nv)
    u_ref = 0.1 * rng.standard_normal(nu) if seed % 5 == 1 else np.zeros(nu)
    x_ref = 0.1 * rng.standard_normal(nx) if seed % 5 == 2 else np.zeros(nx)
    return Case(A, B, C, Bv, Dv, N, Nu, p, W, cons, soft, 50.0, x0, r, u_prev, v, u_ref, x_ref)


SEEDS = list(range(16)) + [20, 32]  # 20: active slack; 32: infeasible


@pytest.mark.parametrize("seed", SEEDS)
def test_random_plants_match_cvxpy(seed):
    case = random_case(seed, "inf" if seed % 2 == 0 else 1)
    ctrl = case.controller()
    sol = ctrl.solve(case.x0, **case.solve_kwargs())
    ref = case.reference("HIGHS" if seed % 3 else "CLARABEL")
    if not np.isfinite(ref):
        assert sol.status is rc.Status.INFEASIBLE
        return
    assert sol.ok, sol
    scale = max(1.0, abs(ref))
    assert abs(sol.cost - ref) <= TOL * scale
    # recede's plan is feasible and attains the cost under the test's own cost function
    assert case.violation(sol.U, sol.slack) <= SAFETY * HIGHS_FEAS_TOL * scale
    assert abs(case.cost(sol.U, sol.slack) - ref) <= TOL * scale
    X, Y = case.rollout(sol.U)
    np.testing.assert_allclose(sol.X, X, atol=1e-8)
    np.testing.assert_allclose(sol.Y, Y, atol=1e-8)


def test_every_constraint_kind_and_both_norms_covered():
    seen, norms = set(), set()
    for seed in SEEDS:
        case = random_case(seed, "inf" if seed % 2 == 0 else 1)
        norms.add(case.p)
        seen |= {("poly_" if isinstance(c, tuple) and len(c) == 3 else "") + k for k, c in case.cons.items()
                 if k != "terminal"}
        seen |= {"terminal"} if "terminal" in case.cons else set()
        seen |= {f"soft_{k}" for k in case.soft}
    assert seen >= set(KINDS) and norms == {"inf", 1}


def test_repeated_solves_only_change_the_right_hand_side():
    case = random_case(3, "inf")
    ctrl = case.controller()
    rng = np.random.default_rng(7)
    for _ in range(5):  # warm-started solves at new states agree with fresh controllers and cvxpy
        case.x0 = 0.5 * rng.standard_normal(case.nx)
        sol = ctrl.solve(case.x0, **case.solve_kwargs())
        fresh = ctrl.replace().solve(case.x0, **case.solve_kwargs())
        ref = case.reference()
        if np.isfinite(ref):
            assert sol.ok and abs(sol.cost - ref) <= TOL * max(1.0, abs(ref))
            assert abs(fresh.cost - sol.cost) <= TOL * max(1.0, abs(ref))
        else:
            assert sol.status is rc.Status.INFEASIBLE


# -- infeasibility and fallback, as LinearMPC ------------------------------------------------------
def double_integrator():
    return rc.LinearSystem(np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]]),
                           np.array([[1.0, 0.0]]), dt=1.0)


@pytest.mark.parametrize("norm", ["inf", 1])
def test_infeasible_raise_and_fallback_like_linear_mpc(norm):
    plant = double_integrator()
    kwargs = dict(weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0)))
    bad = [0.0, 3.0]
    strict = LPMPC(plant, 5, norm=norm, **kwargs)
    sol = strict.solve(bad, r=[0.0])
    assert sol.status is rc.Status.INFEASIBLE and not sol.usable and np.isnan(sol.u).all()
    assert np.isnan(sol.X).all() and sol.X.shape == (6, 2)
    with pytest.raises(InfeasibleError, match="INFEASIBLE"):
        strict(bad, r=[0.0])
    lenient = LPMPC(plant, 5, norm=norm, on_failure="fallback", **kwargs)
    qp = rc.LinearMPC(plant, 5, on_failure="fallback", **kwargs)
    first = lenient.solve([0.5, 0.0], r=[0.0])
    assert first.ok
    second = lenient.solve(bad, r=[0.0])
    assert second.status is rc.Status.FALLBACK and second.cause is rc.Status.INFEASIBLE
    np.testing.assert_allclose(second.u, first.U[1])
    np.testing.assert_allclose(lenient(bad, r=[0.0]), first.U[2])
    assert second.X.shape == (6, 2) and np.isfinite(second.X).all()
    # with no earlier plan both hold u_prev projected onto the input bounds
    no_plan = lenient.replace().solve(bad, r=[0.0], u_prev=[0.7])
    qp_no_plan = qp.solve(bad, r=[0.0], u_prev=[0.7])
    assert no_plan.status is qp_no_plan.status is rc.Status.FALLBACK
    np.testing.assert_allclose(no_plan.U, qp_no_plan.U)
    np.testing.assert_allclose(no_plan.X, qp_no_plan.X)


def test_soft_constraints_restore_feasibility_with_linear_penalty():
    plant = double_integrator()
    soft = LPMPC(plant, 5, weights=rc.Weights(y=1.0, u=0.1),
                 constraints=rc.Constraints(u=(-0.2, 0.2), y=(-1.0, 1.0), soft={"y": 1e3}))
    sol = soft.solve([0.0, 3.0], r=[0.0])
    assert sol.ok and sol.slack > 0.1
    assert np.max(np.abs(sol.Y[1:, 0])) <= 1.0 + sol.slack + 1e-8


# -- the notes' claim: LP small-signal inputs are less smooth than QP ones -----------------------------
def tracking_plant():
    # G(s) = 1 / (s^2 + 0.4 s + 1), Ts = 0.5
    return rc.LinearSystem.from_continuous(np.array([[0.0, 1.0], [-1.0, -0.4]]), np.array([[0.0], [1.0]]),
                                           np.array([[1.0, 0.0]]), dt=0.5)


def closed_loop(ctrl, plant, r, steps=40):
    x, u = np.zeros(2), np.zeros(1)
    us = []
    for _ in range(steps):
        u = ctrl(x, r=[r], u_prev=u)
        us.append(u[0])
        x = plant.A @ x + plant.B @ u
    return np.array(us)


@pytest.mark.parametrize("norm", ["inf", 1])
def test_lp_small_signal_input_less_smooth_than_qp(norm):
    # a small reference step (r = 0.1, far from the input bounds): the constraints never bind, so
    # only the cost shapes the response
    plant = tracking_plant()
    cons = rc.Constraints(u=(-3.0, 3.0))
    total_variation = lambda u: float(np.abs(np.diff(u)).sum())  # noqa: E731
    # values that differ by more than 10x HiGHS' tolerance (rounding to 6 decimals split a value at a .5e-6 edge)
    distinct = lambda u: 1 + int(np.count_nonzero(np.diff(np.sort(u.ravel())) > SAFETY * HIGHS_FEAS_TOL))  # noqa: E731
    # input weight: the QP input settles, the LP input keeps hopping between vertices
    weights = rc.Weights(y=1.0, u=0.1)
    u_lp = closed_loop(LPMPC(plant, 15, norm=norm, weights=weights, constraints=cons), plant, 0.1)
    u_qp = closed_loop(rc.LinearMPC(plant, 15, weights=weights, constraints=cons), plant, 0.1)
    tail = slice(20, None)  # the final phase
    assert total_variation(u_lp[tail]) > 0.3
    assert total_variation(u_lp[tail]) > 20.0 * total_variation(u_qp[tail])
    # increment weight: the LP input sits on a few values, the QP input glides through many
    weights = rc.Weights(y=1.0, du=0.1)
    u_lp = closed_loop(LPMPC(plant, 15, norm=norm, weights=weights, constraints=cons), plant, 0.1)
    u_qp = closed_loop(rc.LinearMPC(plant, 15, weights=weights, constraints=cons), plant, 0.1)
    assert distinct(u_lp) <= 4 < 10 <= distinct(u_qp)


# -- construction, API --------------------------------------------------------------------------------
def test_api_repr_replace_and_errors():
    plant = double_integrator()
    ctrl = LPMPC(plant, 4, norm=1, weights=rc.Weights(y=1.0, du=0.5), constraints=rc.Constraints(u=1.0))
    assert "LPMPC(" in repr(ctrl) and "norm=1" in repr(ctrl)
    other = ctrl.replace(norm="inf")
    assert other.norm == "inf" and ctrl.norm == 1
    with pytest.raises(DimensionError, match="LPMPC.solve"):
        ctrl.solve([0.0, 0.0, 0.0], r=[0.0])
    with pytest.raises(AttributeError):
        ctrl.horizon = 3
    with pytest.raises(InvalidParameterError, match="norm"):
        LPMPC(plant, 4, norm=2)
    with pytest.raises(InvalidParameterError, match="lqr"):
        LPMPC(plant, 4, weights=rc.Weights(y=1.0, u=1.0, terminal="lqr"))
    with pytest.raises(TypeError):
        ctrl.solve([0.0, 0.0], bogus=1)
    u = ctrl([1.0, 0.0], r=[0.0])
    assert u.shape == (1,) and abs(u[0]) <= 1.0 + 1e-9
