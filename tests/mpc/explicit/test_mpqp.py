"""Multiparametric QP: laws against an independent QP solver, value functions, degenerate cases, bad input."""

import cvxpy as cp
import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError
from recede.mpc.explicit._mpqp import solve_mpqp
from recede.qp import ParametricQP, Status, make_backend
from support.tolerances import TIGHT_AGREEMENT, TIGHT_PRIMAL_TOL, tight

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

TIGHT_DAQP = {"primal_tol": TIGHT_PRIMAL_TOL}

C2 = np.array([[1.0, 0.0]])
BOX = rc.Box([-10.0, -10.0], [10.0, 10.0])


def regulator(N, **constraints):
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], C2, dt=1.0)
    return rc.LinearMPC(plant, N, weights=rc.Weights(x=C2.T @ C2, u=0.1, terminal=np.eye(2) - C2.T @ C2),
                        constraints=rc.Constraints(u=(-1, 1), **constraints))


def with_rows(qp, A, wl, Sl, wu, Su, equality=None):
    """qp with extra general rows appended."""
    nth = qp.n_parameters
    A = np.atleast_2d(np.asarray(A, float))
    k = A.shape[0]
    eq = np.zeros(k, bool) if equality is None else np.asarray(equality, bool)
    A0 = np.asarray(qp.A).reshape(-1, qp.n_variables)
    return ParametricQP(np.asarray(qp.H), qp.F, qp.f0, np.vstack([A0, A]), np.r_[qp.wl, wl],
                        np.vstack([qp.Sl, np.reshape(Sl, (k, nth))]), np.r_[qp.wu, wu],
                        np.vstack([qp.Su, np.reshape(Su, (k, nth))]), qp.lb, qp.ub, np.r_[qp.equality, eq],
                        qp.Y, qp.y0, qp.c0)


_STACKS = {}


def law_at(sol, theta):
    """The law of the first region of ``sol`` holding theta (all region rows in one product), or (None, None)."""
    if id(sol) not in _STACKS:
        A = np.vstack([r.polytope.A for r in sol.regions]) if sol.regions else np.zeros((0, sol.bound.dim))
        b = np.concatenate([r.polytope.b for r in sol.regions]) if sol.regions else np.zeros(0)
        starts = np.cumsum([0] + [r.polytope.b.shape[0] for r in sol.regions])[:-1]
        _STACKS[id(sol)] = (sol, A, b, starts)
    _, A, b, starts = _STACKS[id(sol)]
    if not sol.regions:
        return None, None
    hit = np.flatnonzero(np.maximum.reduceat(A @ theta - b, starts) <= 1e-8)
    if not hit.size:
        return None, None
    reg = sol.regions[hit[0]]
    return reg.F @ theta + reg.g, reg


def clarabel(qp, theta):
    """The QP at theta through cvxpy + Clarabel (independent of DAQP and of the mpQP)."""
    z = cp.Variable(qp.n_variables)
    f, lo, hi = qp.vectors(theta)
    A = np.asarray(qp.A).reshape(-1, qp.n_variables)
    cons = []
    if np.isfinite(qp.lb).any() or np.isfinite(qp.ub).any():
        cons += [z <= np.where(np.isfinite(qp.ub), qp.ub, 1e9), z >= np.where(np.isfinite(qp.lb), qp.lb, -1e9)]
    if A.shape[0]:
        cons += [A @ z <= np.where(np.isfinite(hi), hi, 1e9), A @ z >= np.where(np.isfinite(lo), lo, -1e9)]
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(np.asarray(qp.H))) + f @ z), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9)
    assert prob.status in ("optimal", "infeasible"), prob.status
    return z.value if prob.status == "optimal" else None


@pytest.fixture(scope="module")
def notes3():
    mpc = regulator(3, x=([-np.inf, -1.0], None))  # theta-dependent rows too
    return mpc, solve_mpqp(mpc.qp, BOX)


def test_laws_match_clarabel_and_value_function(notes3):
    mpc, sol = notes3
    qp = mpc.qp
    rng = np.random.default_rng(0)
    checked = 0
    for theta in rng.uniform(-10, 10, (150, 2)):
        z, reg = law_at(sol, theta)
        ref = clarabel(qp, theta)
        assert (z is None) == (ref is None)
        if z is None:
            continue
        np.testing.assert_allclose(z, ref, atol=1e-6)
        Q, q, c = reg.value
        value = 0.5 * z @ qp.H @ z + (qp.f0 + theta @ qp.F) @ z
        np.testing.assert_allclose(0.5 * theta @ Q @ theta + q @ theta + c, value, atol=1e-9, rtol=1e-9)
        checked += 1
    assert checked > 50


def test_region_data_consistent(notes3):
    mpc, sol = notes3
    backend = make_backend(mpc.qp, "daqp", TIGHT_DAQP)  # asked for the mpQP's own 1e-10
    assert sol.regions and sol.qp_solves >= 1
    for reg in sol.regions:
        assert reg.radius > 0 and reg.polytope.contains(reg.center)
        res = backend.solve(np.asarray(reg.center))
        assert res.status is Status.OPTIMAL
        np.testing.assert_allclose(reg.F @ reg.center + reg.g, res.z, atol=TIGHT_AGREEMENT)
        # the active set is what the constraints say at the centre
        z = res.z
        G, W, S = mpc.qp.one_sided()
        assert set(reg.active_set) <= set(range(mpc.qp.n_variables + mpc.qp.n_constraints))
        assert np.all(G @ z <= W + S @ reg.center + 1e-8)
    assert len({r.sides for r in sol.regions}) == len(sol.regions)
    assert all(tuple(k for k, _ in r.sides) == r.active_set for r in sol.regions)


def _agree(sol_a, sol_b, mpc, n=3000, seed=1):
    rng = np.random.default_rng(seed)
    for theta in rng.uniform(-10, 10, (n, 2)):
        za, _ = law_at(sol_a, theta)
        zb, _ = law_at(sol_b, theta)
        assert (za is None) == (zb is None), theta
        if za is not None:
            np.testing.assert_allclose(za[mpc._u_index[0]], zb[mpc._u_index[0]], atol=1e-8)


def test_duplicate_constraints():
    mpc = regulator(2)
    qp = mpc.qp
    base = solve_mpqp(qp, BOX)
    # the input bounds again as general rows: every active bound is doubled (LICQ fails everywhere)
    dup = with_rows(qp, np.eye(2), -np.ones(2), np.zeros((2, 2)), np.ones(2), np.zeros((2, 2)))
    sol = solve_mpqp(dup, BOX)
    assert len(sol.regions) == len(base.regions)
    _agree(sol, base, mpc)


def test_implied_constraint_active_at_a_vertex():
    # u0 + u1 <= 2 is implied by the bounds and active only with both at +1: three active rows in 2-D
    mpc = regulator(2)
    qp = mpc.qp
    sol = solve_mpqp(with_rows(qp, [[1.0, 1.0]], [-np.inf], [[0, 0]], [2.0], [[0, 0]]), BOX)
    _agree(sol, solve_mpqp(qp, BOX), mpc)


def test_constraint_active_on_lower_dimensional_set():
    # u0 <= 1 + x1 and u0 <= 1 are both active only on the line x1 = 0: that region is skipped
    mpc = regulator(2)
    qp = mpc.qp
    sol = solve_mpqp(with_rows(qp, [[1.0, 0.0]], [-np.inf], [[0, 0]], [1.0], [[1.0, 0.0]]), BOX)
    tighter = with_rows(qp, [[1.0, 0.0]], [-np.inf], [[0, 0]], [1.0], [[1.0, 0.0]])
    backend = make_backend(tighter, "daqp", TIGHT_DAQP)
    rng = np.random.default_rng(2)
    for theta in rng.uniform(-10, 10, (2000, 2)):
        z, _ = law_at(sol, theta)
        res = backend.solve(theta)
        assert (z is None) == (res.status is not Status.OPTIMAL), theta
        if z is not None:
            np.testing.assert_allclose(z, res.z, atol=1e-7)
    assert all(reg.radius > 1e-8 for reg in sol.regions)


def test_equality_row_matches_control_horizon_one():
    # u1 = u0 as an equality row gives the law of control_horizon=1 (independent transcription)
    mpc = regulator(2)
    qp = with_rows(mpc.qp, [[1.0, -1.0]], [0.0], [[0, 0]], [0.0], [[0, 0]], equality=[True])
    sol = solve_mpqp(qp, BOX)
    blocked = tight(regulator(2).replace(control_horizon=1))
    assert all(qp.n_variables + 0 in reg.active_set for reg in sol.regions)  # the equality row: always active
    rng = np.random.default_rng(3)
    for theta in rng.uniform(-10, 10, (500, 2)):
        z, _ = law_at(sol, theta)
        np.testing.assert_allclose(z[0], blocked(theta)[0], atol=TIGHT_AGREEMENT)


def test_progress_callback_and_bad_input():
    mpc = regulator(2)
    calls = []
    solve_mpqp(mpc.qp, BOX, progress=lambda found, left: calls.append((found, left)))
    assert calls and calls[-1][1] == 0 and calls[-1][0] == 9
    with pytest.raises(DimensionError, match="dimension"):
        solve_mpqp(mpc.qp, rc.Box([-1.0] * 3, [1.0] * 3))
    with pytest.raises(InvalidParameterError, match="bounded"):
        solve_mpqp(mpc.qp, rc.Polytope([[1.0, 0.0]], [1.0]))
    with pytest.raises(InvalidParameterError, match="Polytope"):
        solve_mpqp(mpc.qp, "box")
    sparse = mpc.replace(formulation="sparse")
    with pytest.raises(InvalidParameterError, match="dense"):
        solve_mpqp(sparse.qp, rc.Box([-1.0] * sparse.qp.n_parameters, [1.0] * sparse.qp.n_parameters))


def test_empty_bound_and_infeasible_everywhere():
    mpc = regulator(2, x=([-np.inf, -1.0], None))
    # velocities below -3 cannot be brought above -1 in one step with |u| <= 1
    sol = solve_mpqp(mpc.qp, rc.Box([-1.0, -6.0], [1.0, -5.0]))
    assert sol.regions == ()


def test_scaled_duplicate_rows():
    # 2 u0 <= 2 and -3 u0 <= 3 repeat the bounds of u0 at another scale: dependent active rows again
    mpc = regulator(3)
    qp = mpc.qp
    nz = qp.n_variables
    rows = np.zeros((2, nz))
    rows[0, 0], rows[1, 0] = 2.0, -3.0
    sol = solve_mpqp(with_rows(qp, rows, [-np.inf, -np.inf], np.zeros((2, 2)), [2.0, 3.0], np.zeros((2, 2))), BOX)
    base = solve_mpqp(qp, BOX)
    assert len(sol.regions) == len(base.regions) == 19
    _agree(sol, base, mpc)


def test_facet_routes_agree(monkeypatch):
    # the vertex route (one step from each facet's centroid, neighbour guessed from the facet's row) and the
    # LP route (facet pieces by Chebyshev LPs, a QP at every step) find the same partition
    import recede.mpc.explicit._mpqp as mpqp

    mpc = regulator(4, x=([-np.inf, -1.0], None))
    fast = solve_mpqp(mpc.qp, BOX)
    monkeypatch.setattr(mpqp, "_VERTEX_DIM", 0)
    slow = solve_mpqp(mpc.qp, BOX)
    assert len(fast.regions) == len(slow.regions) and slow.qp_solves >= len(slow.regions) > fast.qp_solves
    assert {r.sides for r in fast.regions} == {r.sides for r in slow.regions}
    _agree(fast, slow, mpc, n=1000)


def ppopt_solution(qp, bound, algorithm="geometric"):
    """The same mpQP solved by PPOPT (min 1/2 z'Hz + theta'F z + f0'z s.t. G z <= W + S theta, theta in bound)."""
    import contextlib
    import io

    from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm
    from ppopt.mp_solvers.solve_mpqp import solve_mpqp as ppopt_solve_mpqp
    from ppopt.mpqp_program import MPQP_Program

    G, W, S = qp.one_sided()
    with contextlib.redirect_stdout(io.StringIO()):  # Gurobi's licence banner
        program = MPQP_Program(G, W.reshape(-1, 1), np.asarray(qp.f0).reshape(-1, 1), np.asarray(qp.F).T,
                               np.asarray(qp.H), bound.A, bound.b.reshape(-1, 1), S)
        return ppopt_solve_mpqp(program, getattr(mpqp_algorithm, algorithm))


@pytest.mark.parametrize("N", [2, 3, 4, 5])
def test_regions_and_laws_match_ppopt(N):
    mpc = regulator(N, x=([-np.inf, -1.0], None))  # a state constraint: the feasible set is part of the box
    ours = solve_mpqp(mpc.qp, BOX)
    theirs = ppopt_solution(mpc.qp, BOX)
    assert len(theirs.critical_regions) == len(ours.regions)
    rng = np.random.default_rng(N)
    inside = 0
    for theta in rng.uniform(-10, 10, (600, 2)):
        z, _ = law_at(ours, theta)
        ref = theirs.evaluate(theta.reshape(-1, 1))
        assert (z is None) == (ref is None), theta
        if z is not None:
            inside += 1
            np.testing.assert_allclose(z, np.asarray(ref).reshape(-1), atol=1e-6)
    assert 100 < inside < 550


def test_a_failed_qp_is_not_taken_for_infeasibility(monkeypatch):
    """Where the stepping QP fails numerically, the partition reports a gap (a warning), instead of treating
    the point as outside the feasible set and silently leaving the piece uncovered."""
    import recede.mpc.explicit._mpqp as mpqp
    from recede.qp import QPResult

    mpc = regulator(4, x=([-np.inf, -1.0], None))
    monkeypatch.setattr(mpqp, "_VERTEX_DIM", 0)  # every facet is crossed by a QP at a stepped point
    real = mpqp.make_backend

    def flaky(*args, **kwargs):
        backend = real(*args, **kwargs)
        solve = backend.solve

        class Flaky:
            name = backend.name

            def solve(self, theta, active=True):
                if theta[0] > 5.0:
                    return QPResult(np.full(len(solve(theta).z), np.nan), float("nan"), Status.NUMERICAL_ERROR, 0,
                                    0.0, (), "DAQP exit flag -2: cycling")
                return solve(theta, active)
        return Flaky()

    monkeypatch.setattr(mpqp, "make_backend", flaky)
    with pytest.warns(rc.errors.RecedeWarning, match="could not be crossed"):
        solve_mpqp(mpc.qp, BOX)
