"""Per-stage constraints of LinearMPC: the notes' x2 >= -1 at k = 1 only, (N, n) bounds, Constraints.stages.

The independent route is a small cvxpy problem written here from DESIGN.md's statement with explicit states and
bounds indexed by stage (tests/mpc/reference_cvxpy.py holds one bound per field); it imports nothing of recede.
"""

from __future__ import annotations

import shutil
from typing import Any

import cvxpy as cp
import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError

pytestmark = pytest.mark.numerics

A2 = np.array([[1.0, 1.0], [0.0, 1.0]])
B2 = np.array([[0.0], [1.0]])
C2 = np.array([[1.0, 0.0]])
# the moves are compared at 1e-6: DAQP and Clarabel (1e-10 here) both solve far tighter than that
TOL = 1e-6
FORMULATIONS = ("condensed", "sparse")


def notes_weights() -> rc.Weights:
    # the notes sum y_k^2 for k = 0..N-1 and add x_N' x_N: Qy = 1 with terminal I - C'C (as test_linear does)
    return rc.Weights(y=1.0, u=0.1, terminal=np.eye(2) - C2.T @ C2)


def notes_staged_mpc(formulation: str = "condensed") -> rc.LinearMPC:
    return rc.LinearMPC(rc.LinearSystem(A2, B2, C2, dt=1.0), 2, weights=notes_weights(), formulation=formulation,
                        constraints=rc.Constraints(u=(-1, 1), x=((-np.inf, -1.0), None), stages={"x": [1]}))


def reference_moves(A: np.ndarray, B: np.ndarray, C: np.ndarray, N: int, Nu: int, x0: Any, *, Qy: float,
                    Ru: float, Rdu: float, P: np.ndarray, bounds: dict[str, tuple[np.ndarray, np.ndarray]],
                    r: Any = None, u_prev: Any = None, soft_y: float | None = None,
                    K: np.ndarray | None = None) -> np.ndarray | None:
    """DESIGN.md's problem in cvxpy; ``bounds[name] = (lo, hi)`` of shape (N, n), row i for stage i (u, du) or
    i + 1 (y, x), infinite where free; ``K``: u_k = K x_k for k >= Nu (else u_k = u_{Nu-1}). Returns U (N, nu),
    or None when infeasible."""
    nx, nu = B.shape
    ny = C.shape[0]
    X, U = cp.Variable((N + 1, nx)), cp.Variable((N, nu))
    eps = cp.Variable(nonneg=True) if soft_y is not None else None
    r_ = np.zeros(ny) if r is None else np.asarray(r, float)
    up = np.zeros(nu) if u_prev is None else np.asarray(u_prev, float)
    cons = [X[0] == np.asarray(x0, float)]
    cons += [X[k + 1] == A @ X[k] + B @ U[k] for k in range(N)]
    cons += [U[k] == (U[Nu - 1] if K is None else K @ X[k]) for k in range(Nu, N)]
    cost = 0
    for k in range(N):
        du = U[k] - (up if k == 0 else U[k - 1])
        y = C @ X[k + 1]
        cost += Qy * cp.sum_squares(y - r_) + Ru * cp.sum_squares(U[k]) + Rdu * cp.sum_squares(du)
        for name, expr in (("u", U[k]), ("du", du), ("y", y), ("x", X[k + 1])):
            if name not in bounds:
                continue
            lo, hi = bounds[name][0][k], bounds[name][1][k]
            relax = eps if (name == "y" and eps is not None) else 0.0
            for i in np.flatnonzero(np.isfinite(lo)):
                cons.append(expr[i] >= lo[i] - relax)
            for i in np.flatnonzero(np.isfinite(hi)):
                cons.append(expr[i] <= hi[i] + relax)
    cost += cp.quad_form(X[N], P)
    if eps is not None:
        cost += soft_y * cp.square(eps)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    if prob.status != "optimal":
        return None
    return np.array(U.value)


# ------------------------------------------------------------------------------------------ the notes' example
def test_notes_state_constraint_at_k1_only_gives_the_printed_five_rows():
    """The notes' G, W, S (x2 >= -1 at k = 1): rows compared as a set (recede orders the simple bounds first);
    recede does not scale these rows, so the entries must agree exactly (to 1e-12) and not only up to a factor."""
    mpc = notes_staged_mpc()
    G, W, S = mpc.qp.one_sided()
    Sx = S[:, mpc.layout.x]
    assert G.shape == (5, 2)
    got = sorted(tuple(np.round(np.concatenate([g, [w], s]), 12) + 0.0) for g, w, s in zip(G, W, Sx))
    G_notes = np.array([[-1, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], float)
    W_notes = np.ones(5)
    S_notes = np.array([[0, 1], [0, 0], [0, 0], [0, 0], [0, 0]], float)
    want = sorted(tuple(np.concatenate([g, [w], s]) + 0.0) for g, w, s in zip(G_notes, W_notes, S_notes))
    assert got == want
    # the cost is that of the unconstrained slide: H, F and Y unchanged
    np.testing.assert_allclose(mpc.qp.H, [[4.2, 2.0], [2.0, 2.2]], atol=1e-12)
    np.testing.assert_allclose(mpc.qp.F[mpc.layout.x], [[2.0, 0.0], [6.0, 2.0]], atol=1e-12)


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_notes_state_constraint_moves_match_cvxpy(formulation):
    mpc = notes_staged_mpc(formulation)
    inf = np.full((2, 2), np.inf)
    x_lo = np.array([[-np.inf, -1.0], [-np.inf, -np.inf]])  # stage 1 only
    bounds = {"u": (-np.ones((2, 1)), np.ones((2, 1))), "x": (x_lo, inf)}
    P = np.eye(2) - C2.T @ C2
    active = 0
    for x in ([0.5, -2.0], [1.0, -1.5], [-0.3, 0.7], [2.0, -0.2], [0.0, -1.9]):
        want = reference_moves(A2, B2, C2, 2, 2, x, Qy=1.0, Ru=0.1, Rdu=0.0, P=P, bounds=bounds)
        assert want is not None
        sol = mpc.solve(x)
        np.testing.assert_allclose(sol.U, want, atol=TOL)
        x1 = A2 @ x + B2[:, 0] * sol.U[0, 0]
        assert x1[1] >= -1.0 - TOL
        active += abs(x1[1] + 1.0) <= TOL
    assert active >= 2  # the bound binds at some of these states (x2 = -2: u0 = 1 exactly)
    # (here the k = 2 row the notes leave out never binds: u_1 minimises 0.1 u_1^2 + |x_2|^2, so x_{2,2} = x_{2,1}/11;
    # the rows test above shows it absent, test_per_stage_bounds_match_cvxpy has stages where it matters)


# ------------------------------------------------------------------------------------------- per-stage bounds
def _random_case(seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    nx, nu, ny, N, Nu = 3, 2, 2, 5, 3
    A = rng.normal(size=(nx, nx))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    B, C = rng.normal(size=(nx, nu)), rng.normal(size=(ny, nx))
    u_hi = 0.5 + rng.random((N, nu))
    du_hi = 0.3 + rng.random((N, nu))
    y_lo = -0.4 - rng.random((N, ny))
    y_lo[rng.random((N, ny)) < 0.3] = -np.inf
    x_hi = 0.6 + rng.random((N, nx))
    return dict(A=A, B=B, C=C, N=N, Nu=Nu, u=(-u_hi, u_hi), du=(-du_hi, du_hi), y=(y_lo, np.full((N, ny), np.inf)),
                x=(np.full((N, nx), -np.inf), x_hi), rng=rng)


@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("seed", range(4))
def test_per_stage_bounds_match_cvxpy(formulation, seed):
    c = _random_case(seed)
    model = rc.LinearSystem(c["A"], c["B"], c["C"], dt=1.0)
    P = np.eye(3)
    mpc = rc.LinearMPC(model, c["N"], control_horizon=c["Nu"], formulation=formulation,
                       weights=rc.Weights(y=1.0, u=0.1, du=0.05, terminal=P),
                       constraints=rc.Constraints(u=c["u"], du=c["du"], y=c["y"], x=c["x"]))
    bounds = {k: c[k] for k in ("u", "du", "y", "x")}
    first = rc.LinearMPC(model, c["N"], control_horizon=c["Nu"], formulation=formulation,
                         weights=rc.Weights(y=1.0, u=0.1, du=0.05, terminal=P),
                         constraints=rc.Constraints(**{k: (c[k][0][0], c[k][1][0]) for k in bounds}))
    checked = differs = 0
    for _ in range(6):
        x = c["rng"].normal(size=3)
        r, u_prev = c["rng"].normal(size=2), 0.3 * c["rng"].normal(size=2)
        want = reference_moves(c["A"], c["B"], c["C"], c["N"], c["Nu"], x, Qy=1.0, Ru=0.1, Rdu=0.05, P=P,
                               bounds=bounds, r=r, u_prev=u_prev)
        if want is None:
            continue
        sol = mpc.solve(x, r=r, u_prev=u_prev)
        np.testing.assert_allclose(sol.U, want, atol=TOL)
        differs += not np.allclose(sol.U, first.solve(x, r=r, u_prev=u_prev).U, atol=1e-4)
        checked += 1
    assert checked >= 2
    assert differs >= 1  # the stages' bounds matter: row 0's bounds at every stage give other moves


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_soft_output_bound_on_some_stages_matches_cvxpy(formulation):
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    N = 4
    mpc = rc.LinearMPC(model, N, formulation=formulation, weights=notes_weights(),
                       constraints=rc.Constraints(u=(-1, 1), y=(-0.2, 0.2), stages={"y": [2, 4]},
                                                  soft={"y": 1e3}))
    lo = np.full((N, 1), -np.inf)
    hi = np.full((N, 1), np.inf)
    lo[[1, 3]], hi[[1, 3]] = -0.2, 0.2
    bounds = {"u": (-np.ones((N, 1)), np.ones((N, 1))), "y": (lo, hi)}
    for x in ([2.0, 0.0], [1.0, 0.0], [-0.5, 0.8], [0.1, 0.1]):
        want = reference_moves(A2, B2, C2, N, N, x, Qy=1.0, Ru=0.1, Rdu=0.0, P=np.eye(2) - C2.T @ C2,
                               bounds=bounds, soft_y=1e3)
        np.testing.assert_allclose(mpc.solve(x).U, want, atol=TOL)
    assert mpc.solve([2.0, 0.0]).slack > 0.5  # y_2 = 2 + u_0 >= 1 > 0.2: the slack is used


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_held_move_takes_the_bounds_of_every_stage_it_is_applied_at(formulation):
    # Nu = 1: u_0 is applied at k = 0..N-1, so a bound at stage 2 alone bounds it
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    mpc = rc.LinearMPC(model, 3, control_horizon=1, formulation=formulation, weights=notes_weights(),
                       constraints=rc.Constraints(u=(-0.1, 0.1), stages={"u": [2]}))
    sol = mpc.solve([5.0, 0.0])
    np.testing.assert_allclose(sol.U[:, 0], -0.1, atol=TOL)


def test_uniform_bounds_given_per_stage_give_the_same_qp():
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    N = 3
    per_stage = rc.Constraints(u=(np.full((N, 1), -1.0), np.full((N, 1), 1.0)), x=np.full((N, 2), 2.0),
                               du=(np.full((N, 1), -0.5), 0.5), stages={"y": [1, 2, 3]}, y=(-3, None))
    uniform = rc.Constraints(u=(-1, 1), x=2.0, du=(-0.5, 0.5), y=(-3, None))
    for f in FORMULATIONS:
        a = rc.LinearMPC(model, N, weights=notes_weights(), constraints=per_stage, formulation=f).qp
        b = rc.LinearMPC(model, N, weights=notes_weights(), constraints=uniform, formulation=f).qp
        for name in ("H", "F", "A", "wl", "wu", "Sl", "Su", "lb", "ub"):
            va, vb = getattr(a, name), getattr(b, name)
            va = va.toarray() if hasattr(va, "toarray") else va
            vb = vb.toarray() if hasattr(vb, "toarray") else vb
            np.testing.assert_array_equal(va, vb)  # the same rows built from the same numbers: bit for bit


def test_stage_restricted_polytope():
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    box = rc.Polytope(np.array([[0.0, -1.0]]), np.array([1.0]))  # x2 >= -1
    mpc = rc.LinearMPC(model, 2, weights=notes_weights(),
                       constraints=rc.Constraints(u=(-1, 1), x=box, stages={"x": [1]}))
    np.testing.assert_allclose(mpc.qp.one_sided()[0], notes_staged_mpc().qp.one_sided()[0], atol=0)
    np.testing.assert_allclose(mpc.solve([0.5, -2.0]).U, notes_staged_mpc().solve([0.5, -2.0]).U, atol=TOL)


# ------------------------------------------------------------------------------------------------- bad input
def test_bad_per_stage_input_is_refused_naming_the_argument():
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    with pytest.raises(DimensionError, match=r"Constraints\.x .*\(N, nx\) = \(2, 2\)"):
        rc.LinearMPC(model, 2, constraints=rc.Constraints(x=np.ones((3, 2))))
    with pytest.raises(DimensionError, match=r"Constraints\.u .*\(N, nu\) = \(2, 1\)"):
        rc.LinearMPC(model, 2, constraints=rc.Constraints(u=(np.zeros((2, 2)), 1.0)))
    with pytest.raises(DimensionError, match=r"Constraints\.x has per-stage lo and hi of shapes"):
        rc.Constraints(x=(np.zeros((2, 2)), np.ones((3, 2))))
    with pytest.raises(InvalidParameterError, match=r"Constraints\.x \(row 1\).*lo > hi"):
        rc.Constraints(x=(np.array([[0.0, 0.0], [2.0, 0.0]]), 1.0))
    with pytest.raises(InvalidParameterError, match=r"Constraints\.stages\['x'\] indices must be >= 1"):
        rc.Constraints(x=1.0, stages={"x": [0]})
    with pytest.raises(InvalidParameterError, match=r"Constraints\.stages\['x'\] indices must be at most 2"):
        rc.LinearMPC(model, 2, constraints=rc.Constraints(x=1.0, stages={"x": [3]}))
    with pytest.raises(InvalidParameterError, match=r"Constraints\.stages\['u'\] indices must be at most 1"):
        rc.LinearMPC(model, 2, constraints=rc.Constraints(u=1.0, stages={"u": [2]}))
    with pytest.raises(InvalidParameterError, match=r"restricts 'y', but no 'y' constraint"):
        rc.Constraints(x=1.0, stages={"y": [1]})
    with pytest.raises(InvalidParameterError, match=r"Constraints\.stages keys"):
        rc.Constraints(x=1.0, stages={"z": [1]})
    with pytest.raises(InvalidParameterError, match=r"Constraints\.stages\['x'\] must be a non-empty list"):
        rc.Constraints(x=1.0, stages={"x": [1.5]})
    with pytest.raises(InvalidParameterError, match=r"terminal_set='mpi' needs constraints that hold at every"):
        rc.LinearMPC(model, 2, weights=rc.Weights(y=1.0, u=0.1, terminal="lqr"),
                     constraints=rc.Constraints(u=1.0, x=2.0, stages={"x": [1]}, terminal_set="mpi"))


def test_controllers_without_per_stage_transcription_refuse_it():
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    staged = rc.Constraints(u=(-1, 1), x=((-np.inf, -1.0), None), stages={"x": [1]})
    per_row = rc.Constraints(u=(np.full((2, 1), -1.0), 1.0))
    for cons in (staged, per_row):
        with pytest.raises(InvalidParameterError, match=r"LPMPC does not take per-stage constraints"):
            rc.LPMPC(model, 2, constraints=cons)
        with pytest.raises(InvalidParameterError, match=r"does not take per-stage constraints"):
            rc.OffsetFreeMPC(model, 2, constraints=cons)
        # every other owner resolves without a horizon (robust, stochastic, nonlinear, hybrid families)
        with pytest.raises(InvalidParameterError, match=r"TubeMPC does not take per-stage constraints; got "
                                                        r"Constraints with (x|u) varying"):
            cons.resolve({"u": 1, "du": 1, "y": 1, "x": 2}, "TubeMPC")
    mpc = notes_staged_mpc()
    with pytest.raises(InvalidParameterError, match=r"does not carry over"):
        rc.mpc.scaled_mpc(mpc)


def test_explicit_law_of_a_per_stage_problem_equals_the_online_one():
    # ExplicitMPC works from the LinearMPC's QP, so the per-stage rows carry over as they are
    mpc = rc.LinearMPC(rc.LinearSystem(A2, B2, C2, dt=1.0), 2,
                       weights=rc.Weights(x=C2.T @ C2, u=0.1, terminal=np.eye(2) - C2.T @ C2),
                       constraints=rc.Constraints(u=(-1, 1), x=((-np.inf, -1.0), None), stages={"x": [1]}))
    assert mpc.qp.one_sided()[0].shape == (5, 2)
    empc = rc.ExplicitMPC(mpc, region=rc.Box([-3.0, -3.0], [3.0, 3.0]))
    rng = np.random.default_rng(7)
    checked = 0
    for x in rng.uniform(-3, 3, size=(40, 2)):
        online = mpc.solve(x)
        if not online.ok:
            continue
        np.testing.assert_allclose(empc.solve(x).u, online.u, atol=TOL)
        checked += 1
    assert checked >= 20


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_generated_c_of_a_per_stage_problem_equals_python():
    # the C solver takes the LinearMPC's QP rows as they are (its tolerance is far below 1e-6 on this QP)
    mpc = notes_staged_mpc()
    compiled = rc.compile(mpc)
    for x in ([0.5, -2.0], [1.0, -1.5], [2.0, -0.2], [-1.0, -1.8]):
        np.testing.assert_allclose(compiled.solve(x).U, mpc.solve(x).U, atol=TOL)


# ------------------------------------------------------------------------------------------------ the LQR tail
def lqr_rollout(A: np.ndarray, B: np.ndarray, K: np.ndarray, x: Any, N: int) -> tuple[np.ndarray, np.ndarray]:
    X, U = [np.asarray(x, float)], []
    for _ in range(N):
        U.append(K @ X[-1])
        X.append(A @ X[-1] + B @ U[-1])
    return np.array(U), np.array(X)


@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("Nu", [1, 2, 5])
def test_lqr_tail_with_the_lqr_terminal_weight_is_the_lqr_plan(formulation, Nu):
    """Closed form: unconstrained, with P the DARE's cost-to-go, the free moves are the LQR's too, so the whole
    plan is u_k = K x_k; with tail='hold' and Nu < N it is not."""
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    weights = rc.Weights(y=1.0, u=0.1, terminal="lqr")
    K, _ = rc.dlqr(A2, B2, C2.T @ C2, np.array([[0.1]]))
    mpc = rc.LinearMPC(model, 6, control_horizon=Nu, weights=weights, tail="lqr", formulation=formulation)
    np.testing.assert_allclose(mpc.tail_gain, K, atol=1e-12)
    held = rc.LinearMPC(model, 6, control_horizon=Nu, weights=weights, formulation=formulation)
    for x in ([1.0, -0.5], [-2.0, 0.3]):
        U, X = lqr_rollout(A2, B2, K, x, 6)
        sol = mpc.solve(x)
        np.testing.assert_allclose(sol.U, U, atol=1e-9)  # a linear solve: round-off only
        np.testing.assert_allclose(sol.X, X, atol=1e-9)
        if Nu < 6:
            assert np.abs(held.solve(x).U - U).max() > 1e-3


@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("seed", range(3))
def test_lqr_tail_with_constraints_matches_cvxpy(formulation, seed):
    c = _random_case(seed)
    model = rc.LinearSystem(c["A"], c["B"], c["C"], dt=1.0)
    P = np.eye(3)
    mpc = rc.LinearMPC(model, c["N"], control_horizon=2, formulation=formulation, tail="lqr",
                       weights=rc.Weights(y=1.0, u=0.1, du=0.05, terminal=P),
                       constraints=rc.Constraints(u=c["u"], du=c["du"], y=c["y"], x=c["x"]))
    K = rc.dlqr(c["A"], c["B"], c["C"].T @ c["C"], 0.1 * np.eye(2))[0]
    np.testing.assert_allclose(mpc.tail_gain, K, atol=1e-10)
    bounds = {k: c[k] for k in ("u", "du", "y", "x")}
    checked = 0
    for _ in range(6):
        x = 0.5 * c["rng"].normal(size=3)
        r, u_prev = c["rng"].normal(size=2), 0.3 * c["rng"].normal(size=2)
        want = reference_moves(c["A"], c["B"], c["C"], c["N"], 2, x, Qy=1.0, Ru=0.1, Rdu=0.05, P=P,
                               bounds=bounds, r=r, u_prev=u_prev, K=K)
        sol = mpc.solve(x, r=r, u_prev=u_prev)
        if want is None:
            assert not sol.ok
            continue
        np.testing.assert_allclose(sol.U, want, atol=TOL)
        X = sol.X
        np.testing.assert_allclose(sol.U[2:], X[2:-1] @ K.T, atol=1e-9)  # the tail is the feedback
        checked += 1
    assert checked >= 2


def test_lqr_tail_bad_input_and_refusals():
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    with pytest.raises(InvalidParameterError, match=r"tail"):
        rc.LinearMPC(model, 3, tail="linear")
    with pytest.raises(InvalidParameterError, match=r"tail='lqr' of LinearMPC needs Weights\.u"):
        rc.LinearMPC(model, 3, weights=rc.Weights(y=1.0), tail="lqr")
    mpc = rc.LinearMPC(model, 3, control_horizon=1, weights=rc.Weights(x=C2.T @ C2, u=0.1), tail="lqr",
                       constraints=rc.Constraints(u=(-1, 1)))
    assert rc.LinearMPC(model, 3, weights=rc.Weights(y=1.0, u=0.1)).tail_gain is None
    with pytest.raises(InvalidParameterError, match=r"export: with tail='lqr'"):
        mpc.export()
    with pytest.raises(InvalidParameterError, match=r"must have tail='hold'"):
        rc.ExplicitMPC(mpc, region=rc.Box([-3.0, -3.0], [3.0, 3.0]))
    with pytest.raises(InvalidParameterError, match=r"must have tail='hold'"):
        rc.mpc.PartialEnumerationMPC(mpc, region=rc.Box([-3.0, -3.0], [3.0, 3.0]))


# ------------------------------------------------------------------------------------ tracking-error bounds
def reference_tracking(A, B, C, N, x0, r_rows, e_lo, e_hi, *, Qy, Ru, P, u_bound):
    """cvxpy: DESIGN.md's problem plus e_lo[k-1] <= y_k - r_k <= e_hi[k-1] (r_rows: (N, ny), row k-1 for y_k)."""
    nx, nu = B.shape
    X, U = cp.Variable((N + 1, nx)), cp.Variable((N, nu))
    cons = [X[0] == np.asarray(x0, float), cp.abs(U) <= u_bound]
    cost = 0
    for k in range(N):
        cons.append(X[k + 1] == A @ X[k] + B @ U[k])
        err = C @ X[k + 1] - r_rows[k]
        cost += Qy * cp.sum_squares(err) + Ru * cp.sum_squares(U[k])
        for i in np.flatnonzero(np.isfinite(e_lo[k])):
            cons.append(err[i] >= e_lo[k][i])
        for i in np.flatnonzero(np.isfinite(e_hi[k])):
            cons.append(err[i] <= e_hi[k][i])
    cost += cp.quad_form(X[N], P)
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
    return np.array(U.value) if prob.status == "optimal" else None


@pytest.mark.parametrize("formulation", FORMULATIONS)
def test_tracking_error_bounds_match_cvxpy(formulation):
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    N, P = 4, np.eye(2)
    e = (np.array([[-np.inf], [-0.8], [-0.5], [-0.3]]), np.array([[np.inf], [0.8], [0.5], [0.3]]))
    mpc = rc.LinearMPC(model, N, formulation=formulation, weights=rc.Weights(y=0.1, u=0.1, terminal=P),
                       constraints=rc.Constraints(u=(-1, 1), e=e))
    rng = np.random.default_rng(3)
    binding = 0
    for _ in range(8):
        x = rng.uniform(-1, 1, size=2)
        r = np.cumsum(rng.uniform(-0.3, 0.3, size=(N, 1)), axis=0) + x[0]  # a preview row per stage
        want = reference_tracking(A2, B2, C2, N, x, r, e[0], e[1], Qy=0.1, Ru=0.1, P=P, u_bound=1.0)
        sol = mpc.solve(x, r=r)
        if want is None:
            assert not sol.ok
            continue
        np.testing.assert_allclose(sol.U, want, atol=TOL)
        err = sol.Y[1:, 0] - r[:, 0]
        assert np.all(np.abs(err[1:]) <= e[1][1:, 0] + TOL)
        binding += bool(np.any(np.abs(np.abs(err[1:]) - e[1][1:, 0]) <= 1e-6))
    assert binding >= 1  # some bound binds: the rows matter
    # without an output weight the reference still enters theta (the rows need it)
    bare = rc.LinearMPC(model, N, formulation=formulation, weights=rc.Weights(u=0.1, terminal=P),
                        constraints=rc.Constraints(u=(-1, 1), e=0.5, stages={"e": [N]}))
    assert bare.layout.r is not None
    sol = bare.solve([0.0, 0.0], r=[1.0])
    assert sol.ok and abs(sol.Y[N, 0] - 1.0) <= 0.5 + TOL
    want = reference_tracking(A2, B2, C2, N, [0.0, 0.0], np.ones((N, 1)),
                              np.array([[-np.inf]] * (N - 1) + [[-0.5]]), np.array([[np.inf]] * (N - 1) + [[0.5]]),
                              Qy=0.0, Ru=0.1, P=P, u_bound=1.0)
    np.testing.assert_allclose(sol.U, want, atol=TOL)


def test_tracking_error_bad_input_and_refusals():
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    with pytest.raises(InvalidParameterError, match=r"Constraints\.e .*got a Polytope"):
        rc.Constraints(e=rc.Polytope(np.array([[1.0]]), np.array([1.0])))
    with pytest.raises(DimensionError, match=r"Constraints\.e"):
        rc.LinearMPC(model, 2, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(e=np.array([1.0, 2.0])))
    with pytest.raises(DimensionError, match=r"Constraints\.e has per-stage bounds of shape \(3, 1\)"):
        rc.LinearMPC(model, 2, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(e=np.ones((3, 1))))
    with pytest.raises(InvalidParameterError, match=r"Constraints\.stages\['e'\] indices must be at most 2"):
        rc.LinearMPC(model, 2, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(e=1.0, stages={"e": [3]}))
    with pytest.raises(InvalidParameterError, match=r"LPMPC does not take tracking-error constraints"):
        rc.LPMPC(model, 2, constraints=rc.Constraints(e=1.0))
    with pytest.raises(InvalidParameterError, match=r"tracking-error constraint Constraints\.e depends on"):
        rc.LinearMPC(model, 2, weights=rc.Weights(y=1.0, u=0.1, terminal="lqr"),
                     constraints=rc.Constraints(u=1.0, e=1.0, terminal_set="mpi"))
    mpc = rc.LinearMPC(model, 2, weights=rc.Weights(y=1.0, u=0.1), constraints=rc.Constraints(e=1.0))
    with pytest.raises(InvalidParameterError, match=r"does not carry over"):
        rc.mpc.scaled_mpc(mpc)
    assert [s.signal for s in mpc.constraint_specs()] == []  # e is not among the signals' specs


@pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None, reason="no C compiler")
def test_generated_c_with_tracking_error_bounds_equals_python():
    mpc = rc.LinearMPC(rc.LinearSystem(A2, B2, C2, dt=1.0), 4, weights=rc.Weights(y=0.1, u=0.1, terminal=np.eye(2)),
                       constraints=rc.Constraints(u=(-1, 1), e=0.4, stages={"e": [2, 3, 4]}))
    compiled = rc.compile(mpc)
    for x, r in (([0.5, -0.2], 0.0), ([-0.3, 0.4], 0.5), ([0.1, 0.0], [[0.2], [0.4], [0.6], [0.8]])):
        np.testing.assert_allclose(compiled.solve(x, r=r).U, mpc.solve(x, r=r).U, atol=TOL)


def test_fallback_holds_u_prev_within_the_first_stage_bounds():
    # x1 >= 10 at k = 1 cannot hold from x = 0 with |u| <= 1: the solve fails, the fallback holds u_prev
    # projected onto u_0's bounds (stage 0: |u| <= 0.1), not onto the loosest bounds over the stages
    model = rc.LinearSystem(A2, B2, C2, dt=1.0)
    u_lo = np.array([[-0.1], [-1.0], [-1.0]])
    mpc = rc.LinearMPC(model, 3, weights=notes_weights(), on_failure="fallback",
                       constraints=rc.Constraints(u=(u_lo, -u_lo), x=((10.0, -np.inf), None), stages={"x": [1]}))
    sol = mpc.solve([0.0, 0.0], u_prev=[0.5])
    assert sol.status is rc.Status.FALLBACK
    np.testing.assert_allclose(sol.u, [0.1], atol=0)
