"""Invariant, controllable, reachable and feasible sets: checked by independent LPs and by sampling."""

from __future__ import annotations

import dataclasses
import itertools
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, RecedeWarning, SolverError
from recede.qp import Status
from recede.sets._invariance import (
    InvarianceCertificate,
    control_invariant_set,
    controllable_set,
    disturbance_reachable_sets,
    feasible_set,
    is_invariant,
    maximal_invariant_set,
    minimal_invariant_set,
    pre_set,
)
from recede.sets._reachability import rakovic_parameters
from support.set_checks import facet_margins
from support.tolerances import SET_TOL

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

A_DI = np.array([[1.0, 1.0], [0.0, 1.0]])
B_DI = np.array([[1.0], [0.5]])
ROOT = Path(__file__).resolve().parents[2]


# ----------------------------------------------------------------------------- independent tools
def lp_support(P, d):
    """max d'x over P by scipy's linprog (independent of recede's HiGHS adapter)."""
    res = linprog(-np.asarray(d), A_ub=P.A, b_ub=P.b, bounds=[(None, None)] * P.dim, method="highs")
    assert res.status == 0
    return -res.fun


def verts(P):
    """Vertices of a bounded full-dimensional Polytope via scipy (Chebyshev centre by linprog)."""
    A, b = np.asarray(P.A), np.asarray(P.b)
    norms = np.linalg.norm(A, axis=1)
    res = linprog(np.r_[np.zeros(P.dim), -1.0], A_ub=np.hstack([A, norms[:, None]]), b_ub=b,
                  bounds=[(None, None)] * P.dim + [(0, None)], method="highs")
    return HalfspaceIntersection(np.hstack([A, -b[:, None]]), res.x[:-1]).intersections


def box_vertices(lo, hi):
    return np.array(list(itertools.product(*zip(lo, hi))), dtype=float)


def sample_inside(P, k, rng):
    V = verts(P)
    lo, hi = V.min(axis=0), V.max(axis=0)
    pts = rng.uniform(lo, hi, size=(20 * k, P.dim))
    inside = np.all(pts @ P.A.T <= P.b, axis=1)
    return pts[inside][:k]


def inside(P, x, tol=1e-7):
    return np.all(np.atleast_2d(x) @ np.asarray(P.A).T <= np.asarray(P.b) + tol, axis=1)


def assert_rpi(S, A_cl, W_vertices, rng, W_set=None, tol=1e-7):
    """A_cl S + W inside S: row by row by LP (linprog), and by mapping samples and vertices."""
    for a, bi in zip(S.A, S.b):
        hw = max(W_vertices @ a) if W_vertices is not None else 0.0
        assert lp_support(S, A_cl.T @ a) + hw <= bi + tol
    pts = np.vstack([verts(S), sample_inside(S, 300, rng)])
    Wv = W_vertices if W_vertices is not None else np.zeros((1, S.dim))
    succ = (pts @ A_cl.T)[:, None, :] + Wv[None, :, :]
    assert inside(S, succ.reshape(-1, S.dim), tol).all()
    cert = is_invariant(S, A_cl, W_set)
    assert cert.ok, cert.worst


@pytest.fixture(scope="module")
def di_mrpi():
    """The notes' MRPI example: Q = 0.1 I, R = 1, W = 0.3 inf-ball, X = 5 inf-ball, |u| <= 1."""
    K, _ = rc.dlqr(A_DI, B_DI, 0.1 * np.eye(2), 1.0)
    A_cl = A_DI + B_DI @ K
    W = rc.Box(-0.3 * np.ones(2), 0.3 * np.ones(2))
    X = rc.Polytope(np.vstack([np.eye(2), -np.eye(2), K, -K]), np.r_[5, 5, 5, 5, 1, 1])
    return K, A_cl, W, X, maximal_invariant_set(A_cl, X, W)


@pytest.fixture(scope="module")
def di_drs():
    """The notes' limiting-DRS example: Q = I, R = 10, |w1| <= 0.01, |w2| <= 0.1."""
    K, _ = rc.dlqr(A_DI, B_DI, np.eye(2), 10.0)
    A_cl = A_DI + B_DI @ K
    W = rc.Box([-0.01, -0.1], [0.01, 0.1])
    return A_cl, W


# ------------------------------------------------------------------------------------------ MRPI
def test_mrpi_double_integrator_is_robust_invariant(di_mrpi):
    K, A_cl, W, X, O = di_mrpi
    rng = np.random.default_rng(0)
    assert_rpi(O, A_cl, box_vertices(W.lo, W.hi), rng, W)
    V = verts(O)
    assert inside(X, V).all()                      # inside X and |K x| <= 1
    assert np.abs(V @ K.T).max() <= 1 + 1e-7
    # the notes' example: 14 facets here, symmetric about the origin; each is irredundant by far more than the
    # set tolerance (measured: >= 0.061), so the count is the set's, not the round-off's
    assert O.A.shape[0] == 14
    assert facet_margins(O).min() > 1e6 * SET_TOL
    assert np.allclose(sorted(map(tuple, np.round(V, 8))), sorted(map(tuple, np.round(-V, 8))))


def test_mrpi_double_integrator_is_maximal(di_mrpi):
    """Points just outside leave X under the closed loop for a worst-case disturbance sequence."""
    K, A_cl, W, X, O = di_mrpi
    Wv = box_vertices(W.lo, W.hi)
    rng = np.random.default_rng(1)
    V = verts(O)
    starts = [1.002 * v for v in V] + [1.002 * v for v in sample_boundary(O, 20, rng)]
    for x0 in starts:
        assert not inside(O, x0, tol=0).all()
        assert leaves(x0, A_cl, X, Wv, 60), x0


def sample_boundary(P, k, rng):
    """Points on the boundary of P, on random rays from the origin."""
    out = []
    for d in rng.normal(size=(k, P.dim)):
        t = np.min(np.where(P.A @ d > 0, P.b / np.maximum(P.A @ d, 1e-300), np.inf))
        out.append(t * d)
    return np.array(out)


def leaves(x0, A_cl, X, Wv, steps):
    """Does some disturbance sequence drive x0 out of X within ``steps``? For each row i of X and horizon t,
    the worst sequence is w_{t-1-j} = argmax over vertices of (H_i A^j) w; simulate it exactly."""
    H, h = np.asarray(X.A), np.asarray(X.b)
    for t in range(steps + 1):
        for i in range(H.shape[0]):
            seq = [Wv[np.argmax(Wv @ (H[i] @ np.linalg.matrix_power(A_cl, t - 1 - k)))] for k in range(t)]
            x = np.array(x0, dtype=float)
            for k in range(t):
                x = A_cl @ x + seq[k]
            if H[i] @ x > h[i] + 1e-12:
                return True
    return False


def test_maximal_positively_invariant_nominal(di_mrpi):
    K, A_cl, W, X, O_robust = di_mrpi
    O = maximal_invariant_set(A_cl, X)
    rng = np.random.default_rng(2)
    assert_rpi(O, A_cl, None, rng)
    # the robust set is inside the nominal one
    assert inside(O, verts(O_robust)).all()
    for v in verts(O):
        assert leaves(1.002 * v, A_cl, X, np.zeros((1, 2)), 80)


def test_maximal_invariant_set_errors_and_empty():
    X = rc.Box(-5 * np.ones(2), 5 * np.ones(2))
    with pytest.raises(SolverError, match="max_iterations=30.*spectral radius"):
        maximal_invariant_set(A_DI, X, max_iterations=30)   # {x2 = 0}: not finitely determined
    with pytest.warns(RecedeWarning, match="empty"):
        E = maximal_invariant_set(0.5 * np.eye(2), X, rc.Box(-6 * np.ones(2), 6 * np.ones(2)))
    assert not inside(E, np.zeros(2)).all()
    with pytest.raises(DimensionError):
        maximal_invariant_set(np.eye(3), X)


def test_finite_determination_simple_case():
    """A_cl = 0.5 I, X a box: X is already invariant, determined at t = 1."""
    X = rc.Box(-np.ones(2), np.ones(2))
    O = maximal_invariant_set(0.5 * np.eye(2), X)
    assert O.A.shape[0] == 4 and np.allclose(sorted(O.b), 1.0)
    O = maximal_invariant_set(0.5 * np.eye(2), X, rc.Box(-0.25 * np.ones(2), 0.25 * np.ones(2)))
    assert np.allclose(sorted(O.b), 1.0)           # 0.5 + 0.25 <= 1 still holds
    with pytest.warns(RecedeWarning):                # F_inf is the 1.2-box, larger than X
        maximal_invariant_set(0.5 * np.eye(2), X, rc.Box(-0.6 * np.ones(2), 0.6 * np.ones(2)))


# ------------------------------------------------------------------------------------------ mRPI
def series_support(A, half, d, tol=1e-16):
    """h_{F_inf}(d) = sum_i h_W((A^i)' d) for a centred box W, summed until the terms vanish."""
    total, v = 0.0, np.array(d, dtype=float)
    for _ in range(100_000):
        term = float(np.abs(v) @ half)
        total += term
        if term < tol:
            return total
        v = A.T @ v
    raise AssertionError("series did not converge")


@pytest.mark.parametrize("epsilon", [1e-2, 1e-4])
def test_mrpi_bracket(di_drs, epsilon):
    A_cl, W = di_drs
    half = (W.hi - W.lo) / 2
    E = minimal_invariant_set(A_cl, W, epsilon)
    V = verts(E)
    rng = np.random.default_rng(3)
    D = np.vstack([rng.normal(size=(300, 2)), np.eye(2), -np.eye(2)])
    hE = np.max(D @ V.T, axis=1)
    h_inf = np.array([series_support(A_cl, half, d) for d in D])
    powers = np.array([np.linalg.matrix_power(A_cl, i) for i in range(200)])
    h_s = np.abs(np.einsum("kji,dj->dki", powers, D)) @ half    # (directions, terms): h_W((A^i)' d)
    h_s = h_s.sum(axis=1)                                       # F_s for s = 200
    assert np.all(hE >= h_s - 1e-9)                             # contains F_s for large s
    assert np.all(hE >= h_inf - 1e-9)                           # contains the mRPI
    assert np.all(hE <= h_inf + epsilon * np.abs(D).sum(axis=1) + 1e-9)   # inside F_inf + epsilon B_inf
    assert_rpi(E, A_cl, box_vertices(W.lo, W.hi), rng, W, tol=1e-8)


def test_mrpi_contains_simulated_errors(di_drs):
    A_cl, W = di_drs
    E = minimal_invariant_set(A_cl, W, 1e-4)
    rng = np.random.default_rng(4)
    e = np.zeros((200, 2))
    for _ in range(150):
        e = e @ A_cl.T + rng.choice([-1.0, 1.0], size=e.shape) * (W.hi - W.lo) / 2
        assert inside(E, e, 1e-9).all()


def test_rakovic_parameters_conditions(di_drs):
    A_cl, W = di_drs
    s, alpha = rakovic_parameters(A_cl, W, 1e-4)
    half = (W.hi - W.lo) / 2
    As = np.linalg.matrix_power(A_cl, s)
    # alpha is the least scaling with A^s W inside alpha W (support of A^s W on W's rows)
    assert np.isclose(alpha, max(np.abs(As.T @ f) @ half / (f @ W.hi if f @ W.hi > 0 else -f @ W.lo)
                                 for f in np.vstack([np.eye(2), -np.eye(2)])))
    M = max(sum(float(np.abs(np.linalg.matrix_power(A_cl, i).T @ e) @ half) for i in range(s))
            for e in np.eye(2))
    assert alpha <= 1e-4 / (1e-4 + M)
    s_prev, _ = rakovic_parameters(A_cl, W, 1e-2)
    assert s_prev < s


def test_minimal_invariant_set_errors():
    W = rc.Box(-np.ones(2), np.ones(2))
    with pytest.raises(InvalidParameterError, match="stable"):
        minimal_invariant_set(A_DI, W)
    with pytest.raises(InvalidParameterError, match="interior"):
        minimal_invariant_set(0.5 * np.eye(2), rc.Box([0.0, -1.0], [1.0, 1.0]))
    with pytest.raises(InvalidParameterError, match="epsilon"):
        minimal_invariant_set(0.5 * np.eye(2), W, 0.0)


# -------------------------------------------------------------------------- reachable sets (DRS)
def test_disturbance_reachable_sets(di_drs):
    A_cl, W = di_drs
    Es = disturbance_reachable_sets(A_cl, W, 6)
    assert len(Es) == 7
    half = (W.hi - W.lo) / 2
    rng = np.random.default_rng(5)
    for k, E in enumerate(Es):
        for d in rng.normal(size=(20, 2)):
            exact = sum(float(np.abs(np.linalg.matrix_power(A_cl, i).T @ d) @ half) for i in range(k))
            got = float(np.asarray(E.center) @ d + np.abs(d @ np.asarray(E.generators)).sum()) \
                if hasattr(E, "generators") else lp_support(E, d)
            assert np.isclose(got, exact, atol=1e-12)
    # a general polytope W gives polytopes built from vertex sums
    Wp = rc.Polytope(np.array([[1.0, 0], [0, 1], [-1, -1]]), [0.1, 0.1, 0.1])
    Ps = disturbance_reachable_sets(A_cl, Wp, 3)
    assert isinstance(Ps[3], rc.Polytope)
    Wv = verts(Wp)
    for d in rng.normal(size=(20, 2)):
        exact = sum(max(Wv @ (np.linalg.matrix_power(A_cl, i).T @ d)) for i in range(3))
        assert np.isclose(lp_support(Ps[3], d), exact, atol=1e-9)
    assert inside(Ps[0], np.zeros(2)).all() and not inside(Ps[0], [1e-3, 0]).all()


# ------------------------------------------------------------------------------------- pre-sets
def test_pre_set_forms(di_mrpi):
    K, A_cl, W, X, O = di_mrpi
    Xb = rc.Box(-5 * np.ones(2), 5 * np.ones(2))
    U = rc.Box([-1.0], [1.0])
    rng = np.random.default_rng(6)
    pts = rng.uniform(-8, 8, size=(400, 2))
    # closed loop with K: {x : A_cl x in X - W, K x in U}
    P = pre_set(A_DI, Xb, B=B_DI, U=U, W=W, K=K)
    expect = np.all(np.abs(pts @ A_cl.T) <= 4.7, axis=1) & (np.abs(pts @ K.T)[:, 0] <= 1)
    got = inside(P, pts, 0)
    margin = np.minimum(np.abs(np.abs(pts @ A_cl.T) - 4.7).min(axis=1), np.abs(np.abs(pts @ K.T)[:, 0] - 1))
    assert np.all((got == expect) | (margin < 1e-7))
    # autonomous robust pre-set
    P = pre_set(A_cl, Xb, W=W)
    assert np.array_equal(inside(P, pts, 1e-9), np.all(np.abs(pts @ A_cl.T) <= 4.7 + 1e-9, axis=1))
    # with inputs (projection): x in pre iff some |u| <= 1 keeps A x + B u in X - W (LP per point)
    P = pre_set(A_DI, Xb, B=B_DI, U=U, W=W)
    for x in pts[:150]:
        res = linprog([0.0], A_ub=np.vstack([B_DI, -B_DI]), b_ub=np.r_[4.7 - A_DI @ x, 4.7 + A_DI @ x],
                      bounds=[(-1, 1)], method="highs")
        feasible = res.status == 0
        if feasible != bool(inside(P, x, 1e-9)[0]):
            assert abs(np.max(P.A @ x - P.b)) < 1e-6   # on the boundary


def test_pre_set_rejects_bad_input():
    X = rc.Box(-np.ones(2), np.ones(2))
    with pytest.raises(InvalidParameterError, match="need the input matrix B"):
        pre_set(A_DI, X, K=np.ones((1, 2)))
    with pytest.raises(DimensionError):
        pre_set(np.eye(3), X)


# ----------------------------------------------------------------------- control invariance
@pytest.mark.parametrize("robust", [False, True])
def test_control_invariant_set(di_mrpi, robust):
    K, A_cl, W, X, O = di_mrpi
    plant = rc.LinearSystem(A_DI, B_DI, dt=1.0)
    Xb = rc.Box(-5 * np.ones(2), 5 * np.ones(2))
    U = rc.Box([-1.0], [1.0])
    Wd = W if robust else None
    C = control_invariant_set(plant, Xb, U, Wd)
    Wv = box_vertices(W.lo, W.hi) if robust else np.zeros((1, 2))
    rng = np.random.default_rng(7)
    # every vertex (and samples) admits one u in U with A x + B u + w in C for all vertices w
    Ap, bp = np.asarray(C.A), np.asarray(C.b)
    for x in np.vstack([verts(C), sample_inside(C, 40, rng)]):
        A_ub = np.vstack([Ap @ B_DI for _ in Wv])
        b_ub = np.concatenate([bp - Ap @ (A_DI @ x + w) for w in Wv]) + 1e-7
        assert linprog([0.0], A_ub=A_ub, b_ub=b_ub, bounds=[(-1, 1)], method="highs").status == 0
    # the (robust) invariant set of the LQR loop is inside the maximal control invariant set
    inner = O if robust else maximal_invariant_set(A_cl, X)
    assert inside(C, verts(inner), 1e-7).all()
    assert inside(Xb, verts(C), 1e-7).all()


def test_controllable_set(di_mrpi):
    K, A_cl, W, X, O = di_mrpi
    plant = rc.LinearSystem(A_DI, B_DI, dt=1.0)
    Xb = rc.Box(-5 * np.ones(2), 5 * np.ones(2))
    U = rc.Box([-1.0], [1.0])
    T = maximal_invariant_set(A_cl, X)
    K0 = controllable_set(plant, Xb, U, T, 0)
    assert np.allclose(np.sort(lp_support_all(K0)), np.sort(lp_support_all(T)))
    K3 = controllable_set(plant, Xb, U, T, 3)
    assert inside(K3, verts(T), 1e-7).all()        # T is invariant, so it is 3-step controllable to itself
    # each vertex of K3 is steered into T in 3 steps: one LP over (u0, u1, u2)
    for x in verts(K3):
        assert steer_lp(x, 3, Xb, T).status == 0
    for x in 1.01 * verts(K3):
        assert steer_lp(x, 3, Xb, T).status != 0


def lp_support_all(P):
    return [lp_support(P, d) for d in np.vstack([np.eye(2), -np.eye(2), [[1, 1], [1, -1]]])]


def steer_lp(x0, N, X, T):
    rows, offs = [], []
    for k in range(1, N + 1):
        # x_k = A^k x0 + sum_{j<k} A^{k-1-j} B u_j
        M = np.hstack([np.linalg.matrix_power(A_DI, k - 1 - j) @ B_DI if j < k else np.zeros((2, 1))
                       for j in range(N)])
        free = np.linalg.matrix_power(A_DI, k) @ x0
        H, h = (np.asarray(T.A), np.asarray(T.b)) if k == N else (np.asarray(X.A), np.asarray(X.b))
        rows.append(H @ M)
        offs.append(h - H @ free)
    return linprog(np.zeros(N), A_ub=np.vstack(rows), b_ub=np.concatenate(offs), bounds=[(-1, 1)] * N,
                   method="highs")


# -------------------------------------------------------------------------------- certificates
def test_is_invariant_certificate():
    X = rc.Box(-np.ones(2), np.ones(2))
    cert = is_invariant(X, A_DI)
    assert isinstance(cert, InvarianceCertificate) and not cert.ok
    assert np.isclose(cert.worst, -1.0) and cert.margins.shape == (4,)
    assert "4 rows" in cert.checked
    with pytest.raises(dataclasses.FrozenInstanceError):
        cert.ok = True  # type: ignore[misc]
    with pytest.raises(ValueError):
        cert.margins[0] = 0.0
    ok = is_invariant(X, 0.5 * np.eye(2), rc.Box(-0.5 * np.ones(2), 0.5 * np.ones(2)),
                      U=rc.Box([-1.0], [1.0]), K=[[1.0, 0.0]])
    assert ok.ok and ok.margins.shape == (6,) and np.isclose(ok.worst, 0.0) and "K S inside U" in ok.checked
    with pytest.raises(InvalidParameterError, match="U and K"):
        is_invariant(X, A_DI, K=[[1.0, 0.0]])


# ------------------------------------------------------------------------------ feasible sets
def make_mpc(**kw):
    plant = rc.LinearSystem(A_DI, B_DI, dt=1.0)
    return rc.LinearMPC(plant, horizon=5, weights=rc.Weights(x=[1, 1], u=[1]),
                        constraints=rc.Constraints(u=(-1, 1), x=(-5 * np.ones(2), 5 * np.ones(2))), **kw)


def test_feasible_set_agrees_with_the_qp():
    mpc = make_mpc()
    F = feasible_set(mpc)
    rng = np.random.default_rng(8)
    V = verts(F)
    for x in np.vstack([0.99 * V, sample_inside(F, 60, rng)]):
        assert mpc.solve(x).status is Status.OPTIMAL, x
    outside = [1.01 * v for v in V] + [1.01 * v for v in sample_boundary(F, 30, rng)]
    for x in outside:
        assert mpc.solve(x).status is Status.INFEASIBLE, x
    # the same check against the one-sided QP rows directly (LP feasibility in z)
    G, W, S = mpc.qp.one_sided()
    for x in rng.uniform(-8, 8, size=(100, 2)):
        res = linprog(np.zeros(G.shape[1]), A_ub=G, b_ub=W + S @ x, bounds=[(None, None)] * G.shape[1],
                      method="highs")
        if res.status == 0:
            assert inside(F, x, 1e-7)[0]
        elif res.status == 2:
            assert not inside(F, x, -1e-7)[0]


def test_feasible_set_limits():
    plant = rc.LinearSystem(A_DI, B_DI, dt=1.0)
    tracking = rc.LinearMPC(plant, horizon=5, weights=rc.Weights(y=[1, 1], u=[1]),
                            constraints=rc.Constraints(u=(-1, 1)))
    with pytest.raises(InvalidParameterError, match="state alone"):
        feasible_set(tracking)
    loose = rc.LinearMPC(plant, horizon=3, weights=rc.Weights(x=[1, 1], u=[1]),
                         constraints=rc.Constraints(u=(-1, 1)))
    with pytest.raises(InvalidParameterError, match="unbounded.*region"):
        feasible_set(loose)
    F = feasible_set(loose, region=rc.Box(-2 * np.ones(2), 2 * np.ones(2)))
    assert np.allclose(np.sort(verts(F), axis=0).max(axis=0), 2.0)


# ---------------------------------------------------------------------------- example script
def test_example_script_smoke(tmp_path):
    script = ROOT / "examples" / "sets_double_integrator.py"
    out = subprocess.run([sys.executable, str(script), "--out", str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["drs_limit.png", "mrpi.png"]


# ------------------------------------------------------------------------------- three states
A_3 = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.5], [0.0, 0.0, 0.9]])
B_3 = np.array([[0.0], [0.0], [0.5]])
X_3 = rc.Box(-np.array([4.0, 2.0, 1.0]), np.array([4.0, 2.0, 1.0]))


def test_control_invariant_set_three_states():
    plant = rc.LinearSystem(A_3, B_3, dt=1.0)
    C = control_invariant_set(plant, X_3, rc.Box([-1.0], [1.0]))
    Ap, bp = np.asarray(C.A), np.asarray(C.b)
    for x in verts(C):
        res = linprog([0.0], A_ub=Ap @ B_3, b_ub=bp - Ap @ (A_3 @ x) + 1e-7, bounds=[(-1, 1)], method="highs")
        assert res.status == 0
    assert inside(X_3, verts(C), 1e-7).all()


def test_feasible_set_three_states():
    plant = rc.LinearSystem(A_3, B_3, dt=1.0)
    mpc = rc.LinearMPC(plant, horizon=4, weights=rc.Weights(x=[1, 1, 1], u=[1]),
                       constraints=rc.Constraints(u=(-1, 1), x=(X_3.lo, X_3.hi)))
    F = feasible_set(mpc)
    V = verts(F)
    c = V.mean(axis=0)
    for v in V:
        assert mpc.solve(c + 0.99 * (v - c)).status is Status.OPTIMAL
        assert mpc.solve(c + 1.01 * (v - c)).status is Status.INFEASIBLE


def test_zonotope_disturbance_matches_box(di_mrpi):
    from recede.sets._zonotope import Zonotope

    K, A_cl, W, X, O = di_mrpi
    Oz = maximal_invariant_set(A_cl, X, Zonotope.from_box(W))
    D = np.random.default_rng(9).normal(size=(50, 2))
    assert np.allclose([lp_support(O, d) for d in D], [lp_support(Oz, d) for d in D], atol=1e-9)


# ----------------------------------------------------------------------- tolerances, routes, edge cases
E1, E2 = np.array([1.0, 0.0]), np.array([0.0, 1.0])


@pytest.fixture(params=["vertices", "lps"])
def mpi_route(request, monkeypatch):
    """maximal_invariant_set by its vertex route (2-D to 8-D, bounded X) or by its LP route (forced)."""
    from recede.sets import _invariance

    if request.param == "lps":
        monkeypatch.setattr(_invariance, "vertex_set", lambda H, h: None)
    return request.param


@pytest.mark.parametrize("a, off, excess, cut", [(0.5, 1.0, 0.025, True), (0.05, 10.0, 0.05, False)])
def test_mpi_redundancy_tolerance(mpi_route, a, off, excess, cut):
    """x+ = [[0, a], [0, 0]] x + w, X = [-1, 1] x [-c, c], |w1| <= 1 - a off, w2 = 0: the step-1 row, as a
    unit row, is ``x2 <= off`` and X exceeds it by ``excess = c - off``; from step 2 on every row is zero.
    With tol = 0.01 the row cuts X when the excess is above ``tol (1 + off)`` (0.02 and 0.11 here): 0.025
    over an offset of 1 cuts; 0.05 over an offset of 10 is within the tolerance and X is returned."""
    c = off + excess
    X = rc.Box([-1.0, -c], [1.0, c])
    W = rc.Box([-(1 - a * off), 0.0], [1 - a * off, 0.0])
    S = maximal_invariant_set(np.array([[0.0, a], [0.0, 0.0]]), X, W, tol=0.01)
    h = S.support(np.vstack([E2, -E2, E1, -E1]))
    expected = off if cut else c
    np.testing.assert_allclose(h, [expected, expected, 1.0, 1.0], rtol=1e-9)


@pytest.mark.parametrize("w, empty", [(0.5, False), (0.5525, False), (0.575, True)])
def test_mpi_zero_row_tolerance(mpi_route, w, empty):
    """Nilpotent x+ = [[0, 1], [0, 0]] x + w, X = [-1, 1]^2, |w| <= w: from step 2 the rows are zero with
    offset ``1 - 2 w`` (row x1), i.e. ``0 <= 1 - 2 w``; with tol = 0.1 it fails (empty set, warning) only
    below ``-tol (1 + |1 - 2 w|)``: offsets 0 and -0.105 pass, -0.15 fails. Otherwise the set is
    ``|x2| <= 1 - w`` in X."""
    X = rc.Box(-np.ones(2), np.ones(2))
    W = rc.Box(-w * np.ones(2), w * np.ones(2))
    A_cl = np.array([[0.0, 1.0], [0.0, 0.0]])
    if empty:
        with pytest.warns(RecedeWarning, match="empty"):
            S = maximal_invariant_set(A_cl, X, W, tol=0.1)
        assert S.is_empty()
        return
    S = maximal_invariant_set(A_cl, X, W, tol=0.1)
    np.testing.assert_allclose(S.support(np.vstack([E2, -E2, E1, -E1])), [1 - w, 1 - w, 1.0, 1.0], rtol=1e-9)


def test_mpi_lp_route_one_state():
    """1-D goes by LPs: x+ = 0.5 x + w, |w| <= 0.2, X = [-1, 1] is invariant (0.5 + 0.2 <= 1), so it is
    the MPI, found at the first step; |w| <= 0.6 leaves [-0.8, 0.8] (x <= (1 - 0.6) / 0.5)."""
    X = rc.Box([-1.0], [1.0])
    S = maximal_invariant_set(np.array([[0.5]]), X, rc.Box([-0.2], [0.2]))
    np.testing.assert_allclose(S.support(np.array([[1.0], [-1.0]])), [1.0, 1.0], rtol=1e-12)
    S = maximal_invariant_set(np.array([[0.5]]), X, rc.Box([-0.4], [0.4]), max_iterations=3)
    np.testing.assert_allclose(S.support(np.array([[1.0], [-1.0]])), [1.0, 1.0], rtol=1e-12)
    T = maximal_invariant_set(np.array([[0.5]]), rc.Box([-2.0], [2.0]), rc.Box([-1.0], [1.0]))
    np.testing.assert_allclose(T.support(np.array([[1.0], [-1.0]])), [2.0, 2.0], rtol=1e-12)


@pytest.mark.parametrize("n", [2, 3])
def test_mpi_bounded_sets_need_no_lp(monkeypatch, n):
    """For bounded X in 2-D to 8-D the iteration runs on vertices (the docstring's route): with the LP route
    made to fail, a rotating, contracting loop (cuts over several steps) still gives an invariant set, whose
    vertices come with it (no second enumeration for ``vertices()``), and from 3-D their incidence with the
    rows too (none recomputed for ``volume()``; the 2-D polygon keeps no incidence)."""
    from recede.sets import _invariance, _polytope_ops

    def no_lps(*args, **kwargs):
        raise AssertionError("the LP route was used")

    A_cl = np.array([[0.9, 0.3, 0.0], [-0.3, 0.9, 0.2], [0.0, 0.0, 0.5]])[:n, :n]
    X = rc.Box(-np.ones(n), np.ones(n))
    monkeypatch.setattr(_invariance, "_mpi_by_lps", no_lps)
    S = maximal_invariant_set(A_cl, X)
    assert S.n_constraints > 2 * n                            # the loop cut X
    monkeypatch.setattr(_polytope_ops, "enumerate_set", no_lps)
    if n >= 3:
        monkeypatch.setattr(_polytope_ops, "incidence", no_lps)
    V = S.vertices()
    reference = verts(S)                                      # scipy's halfspace intersection
    assert V.shape == (len(np.unique(np.round(reference, 9), axis=0)), n)
    assert max(np.min(np.linalg.norm(reference - v, axis=1)) for v in V) < 1e-9
    assert S.volume() > 0
    monkeypatch.undo()
    cert = is_invariant(S, A_cl)
    assert cert.ok and S <= X


def test_mpi_2d_stops_at_the_determinedness_index(monkeypatch):
    """In 2-D each step's rows are tested against the current polygon, so the iteration stops at the
    finite-determinedness index t* of the definition: the first t at which every row ``H A^t x <= h`` is
    redundant over ``{H A^j x <= h, j < t}`` (found here by scipy's linprog, every row clear of the
    decision by more than 1e-6). With ``max_iterations = t*`` and the LP route made to fail, it returns
    that set (t* = 3 here; taking the largest support over all rows of a step as each row's value
    would need 5 steps)."""
    from recede.sets import _invariance

    A_cl = np.array([[0.8, 0.5], [-0.4, 0.9]])               # non-normal: the rows' offsets differ
    H = np.vstack([np.eye(2), -np.eye(2)])
    h = np.ones(4)
    rows, offs, t_star = [H], [h], None
    for t in range(1, 60):
        R = H @ np.linalg.matrix_power(A_cl, t)
        cur = rc.Polytope(np.vstack(rows), np.concatenate(offs))
        excess = np.array([lp_support(cur, r) for r in R]) - h
        scale = np.linalg.norm(R, axis=1)
        assert np.all(np.abs(excess) / scale > 1e-6)          # no row near the decision
        if np.all(excess < 0):
            t_star = t
            break
        rows.append(R[excess > 0])
        offs.append(h[excess > 0])
    assert t_star is not None and t_star >= 3

    def no_lps(*args, **kwargs):
        raise AssertionError("the LP route was used")

    monkeypatch.setattr(_invariance, "_mpi_by_lps", no_lps)
    S = maximal_invariant_set(A_cl, rc.Box(-np.ones(2), np.ones(2)), max_iterations=t_star)
    D = np.array([[np.cos(t), np.sin(t)] for t in np.linspace(0, 2 * np.pi, 24, endpoint=False)])
    expected = np.array([lp_support(rc.Polytope(np.vstack(rows), np.concatenate(offs)), d) for d in D])
    np.testing.assert_allclose(S.support(D), expected, rtol=1e-9)


def test_control_invariant_stopping_tolerance():
    """x+ = 2 x + u, |u| <= 1, X = [-1.05, 1.05]: C_k = [-c_k, c_k] with c_{k+1} = (c_k + 1) / 2
    (1.05, 1.025, 1.0125, ...; the limit is 1). With tol = 0.01 the iteration returns C_{k+1} at the first
    k with ``c_k <= c_{k+1} + tol (1 + c_{k+1})``: k = 1 (0.0125 <= 0.020125, while 0.025 > 0.02025 at
    k = 0), so the result is [-1.0125, 1.0125]."""
    plant = rc.LinearSystem(np.array([[2.0]]), np.array([[1.0]]), dt=1.0)
    C = control_invariant_set(plant, rc.Box([-1.05], [1.05]), rc.Box([-1.0], [1.0]), tol=0.01)
    np.testing.assert_allclose(C.support(np.array([[1.0], [-1.0]])), [1.0125, 1.0125], rtol=1e-9)


def test_empty_results_are_the_canonical_empty_polytope():
    """An empty pre-set or controllable set is ``{x : 0 x <= -1}``, the one Polytope.minimal gives."""
    X = rc.Box(-np.ones(2), np.ones(2))
    U = rc.Box([-1.0], [1.0])
    big = rc.Box(-2 * np.ones(2), 2 * np.ones(2))            # X - W is empty
    canonical = rc.Polytope(np.vstack([E1, -E1]), [-1.0, -1.0]).minimal()
    assert canonical.is_empty()
    plant = rc.LinearSystem(np.eye(2), np.ones((2, 1)), dt=1.0)
    for P in (pre_set(np.eye(2), X, B=np.ones((2, 1)), U=U, W=big),
              controllable_set(plant, X, U, X, 1, W=big)):
        assert P.is_empty()
        np.testing.assert_array_equal(P.A, canonical.A)
        np.testing.assert_array_equal(P.b, canonical.b)


def test_four_states_are_within_the_projection_limit():
    """Exact projection is implemented up to 4 states: pre_set with an input, control_invariant_set and
    controllable_set accept a 4-state plant (decoupled: x+ = 0.5 x + B u in the box, so every set is the
    box itself)."""
    n = 4
    A = 0.5 * np.eye(n)
    B = np.eye(n)[:, :1]
    X, U = rc.Box(-np.ones(n), np.ones(n)), rc.Box([-1.0], [1.0])
    plant = rc.LinearSystem(A, B, dt=1.0)
    box = np.vstack([np.eye(n), -np.eye(n)])
    for P in (control_invariant_set(plant, X, U), controllable_set(plant, X, U, X, 1)):
        np.testing.assert_allclose(P.support(box), np.ones(2 * n), rtol=1e-9)
    np.testing.assert_allclose(pre_set(A, X, B=B, U=U).support(box), np.r_[4.0, 2, 2, 2, 4, 2, 2, 2],
                               rtol=1e-9)


class _Plant:
    def __init__(self, A, B):
        self.A, self.B = A, B


def test_plants_without_inputs():
    """A B with no columns (nu = 0): the pre-set is the autonomous one (also when it is unbounded, A
    singular), and the controllable / control invariant sets are those of x+ = A x in X."""
    X = rc.Box(-np.ones(2), np.ones(2))
    none = np.zeros((2, 0))
    for A in (np.array([[0.5, 1.0], [0.0, 0.8]]), np.array([[1.0, 0.0], [0.0, 0.0]])):
        P = pre_set(A, X, B=none)
        Q = pre_set(A, X)
        D = np.vstack([np.eye(2), -np.eye(2), [[1.0, 1.0], [1.0, -1.0]]])
        np.testing.assert_allclose(P.support(D), Q.support(D), rtol=1e-9)
    A = np.array([[0.5, 1.0], [0.0, 0.8]])
    plant = _Plant(A, none)                                  # LinearSystem asks nu >= 1; duck typing does not
    U0 = rc.Polytope(np.zeros((1, 0)), [1.0])                 # the input set of nu = 0
    D = np.vstack([np.eye(2), -np.eye(2), [[1.0, 1.0], [1.0, -1.0]]])
    K2 = controllable_set(plant, X, U0, X, 2)
    expected = X & pre_set(A, X & pre_set(A, X))               # K_2 = X & pre(X & pre(X))
    np.testing.assert_allclose(K2.support(D), expected.support(D), rtol=1e-9)
    C = control_invariant_set(plant, X, U0)
    np.testing.assert_allclose(C.support(D), maximal_invariant_set(A, X).support(D), rtol=1e-7)


def test_plant_and_set_errors_name_the_argument():
    """Messages name plant.A / plant.B / X / U, the function, and the expected shape or dimension."""
    X, U = rc.Box(-np.ones(2), np.ones(2)), rc.Box([-1.0], [1.0])
    for f in (control_invariant_set, lambda p, X, U: controllable_set(p, X, U, X, 1)):
        name = "control_invariant_set" if f is control_invariant_set else "controllable_set"
        with pytest.raises(InvalidParameterError, match=rf"plant\.A of {name} must be numeric"):
            f(_Plant("A", B_DI), X, U)
        with pytest.raises(DimensionError, match=rf"plant\.B of {name} must have shape \(nx, nu\) = \(2, any\)"):
            f(_Plant(A_DI, np.ones((3, 1))), X, U)
        with pytest.raises(InvalidParameterError, match=rf"plant\.B of {name} must be numeric"):
            f(_Plant(A_DI, "B"), X, U)
        with pytest.raises(DimensionError, match=rf"^X has dimension 3 but {name} needs dimension 2"):
            f(_Plant(A_DI, B_DI), rc.Box(-np.ones(3), np.ones(3)), U)
        with pytest.raises(InvalidParameterError, match=rf"^X of {name} must be a Polytope"):
            f(_Plant(A_DI, B_DI), "X", U)
        with pytest.raises(DimensionError, match=rf"^U has dimension 2 but {name} needs dimension 1"):
            f(_Plant(A_DI, B_DI), X, X)
        with pytest.raises(InvalidParameterError, match=rf"^U of {name} must be a Polytope"):
            f(_Plant(A_DI, B_DI), X, 1.0)


def test_defect_plant_A_must_be_square():
    """A non-square plant.A is reported by name (it used to fail inside NumPy's hstack with a ValueError)."""
    X, U = rc.Box(-np.ones(2), np.ones(2)), rc.Box([-1.0], [1.0])
    bad = _Plant(np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0]]), B_DI)
    square = r"plant\.A of control_invariant_set must have shape \(nx, nx\) = \(2, 2\)"
    with pytest.raises(DimensionError, match=square):
        control_invariant_set(bad, X, U)
    with pytest.raises(DimensionError, match=r"plant\.A of controllable_set must have shape"):
        controllable_set(bad, X, U, X, 1)


def test_defect_sets_without_inputs_are_minimal():
    """With nu = 0 the results keep the documented form too: redundant rows removed (they used to be the
    raw stacked rows: 12 for this K_2, whose minimal form has fewer), and the canonical empty Polytope when
    nothing reaches the target (it used to be the infeasible rows themselves)."""
    X = rc.Box(-np.ones(2), np.ones(2))
    A = np.array([[0.5, 1.0], [0.0, 0.8]])
    plant, U0 = _Plant(A, np.zeros((2, 0))), rc.Polytope(np.zeros((1, 0)), [1.0])
    K2 = controllable_set(plant, X, U0, X, 2)
    assert K2.n_constraints == K2.minimal().n_constraints < 12
    P = pre_set(np.array([[0.5, 1.0], [0.5, 1.0]]), X, B=np.zeros((2, 0)))   # a repeated row pair
    assert P.n_constraints == P.minimal().n_constraints
    far = rc.Box(np.array([3.0, 3.0]), np.array([4.0, 4.0]))  # x+ = 0.5 I x cannot leave X for it in one step
    E = controllable_set(_Plant(0.5 * np.eye(2), np.zeros((2, 0))), X, U0, far, 1)
    assert E.is_empty()
    np.testing.assert_array_equal(E.A, np.zeros((1, 2)))
    np.testing.assert_array_equal(E.b, [-1.0])
