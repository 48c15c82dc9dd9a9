"""Property-based laws of the set library (hypothesis), each checked by a route independent of the one tested.

Set algebra: Minkowski support additivity, (P - Q) + Q inside P, support of a linear map, H -> V -> H round
trips, intersection and hull laws, 2-D redundancy removal (clipping) against LPs. Invariance: the maximal
(robust) positively invariant set checked by LP (is_invariant) and by propagating every vertex of the set
with every vertex of W, and against the LP route of the same iteration; the mRPI approximation bracketed by
the exact support series of F_s = sum_{i<s} A^i W.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

import recede as rc
from recede.errors import RecedeWarning
from recede.sets import Zonotope, hull, is_invariant, maximal_invariant_set, minimal_invariant_set
from recede.sets._invariance import _mpi_by_lps
from recede.sets._reachability import normalize_rows, rakovic_parameters, support_function

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

LAWS = settings(derandomize=True, max_examples=30, deadline=None)
SETS = settings(derandomize=True, max_examples=30, deadline=None)
SEEDS = st.integers(0, 2**31 - 1)


# --------------------------------------------------------------------------------- generators
def polytope(seed: int, dim: int) -> rc.Polytope:
    """A bounded full-dimensional polytope: random halfspaces (mixed row norms) or the hull of points."""
    rng = np.random.default_rng(seed)
    if seed % 2:
        pts = rng.normal(size=(int(rng.integers(dim + 1, 12)), dim)) * rng.uniform(0.3, 2.0)
        return rc.Polytope.from_vertices(pts + rng.normal(size=dim))
    m = int(rng.integers(dim + 2, 12))
    N = rng.normal(size=(m, dim))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    c = rng.normal(size=dim)
    A = np.vstack([N, np.eye(dim), -np.eye(dim)])
    b = np.concatenate([N @ c + rng.uniform(0.3, 2.0, size=m), c + 3.0, 3.0 - c])
    s = rng.uniform(0.5, 2.0, size=A.shape[0])
    return rc.Polytope(s[:, None] * A, s * b)


def directions(seed: int, dim: int, k: int = 10) -> np.ndarray:
    rng = np.random.default_rng(seed + 7)
    return np.vstack([np.eye(dim), -np.eye(dim), rng.normal(size=(k, dim))])


def lp_support(P: rc.Polytope, D: np.ndarray) -> np.ndarray:
    """max d'x over P by scipy's linprog (not recede's HiGHS adapter); +inf where unbounded."""
    out = []
    for d in D:
        res = linprog(-d, A_ub=np.asarray(P.A), b_ub=np.asarray(P.b), bounds=(None, None), method="highs")
        assert res.status in (0, 3)
        out.append(-res.fun if res.status == 0 else np.inf)
    return np.array(out)


def vertex_support(P: rc.Polytope, D: np.ndarray) -> np.ndarray:
    """max d'x over the vertices of P (Qhull from its H-representation; no LP)."""
    return np.max(D @ np.asarray(P.vertices()).T, axis=1)


def close(a, b, scale=1.0, tol=1e-7):
    np.testing.assert_allclose(a, b, atol=tol * max(1.0, scale), rtol=tol)


def stable_matrix(rng: np.random.Generator, n: int, rho: float) -> np.ndarray:
    M = rng.normal(size=(n, n))
    return rho * M / np.max(np.abs(np.linalg.eigvals(M)))


def disturbance(seed: int, n: int):
    """A Box, a Zonotope or a general polytope containing the origin in its interior."""
    rng = np.random.default_rng(seed + 3)
    kind = seed % 3
    if kind == 0:
        return rc.Box(-rng.uniform(0.01, 0.05, n), rng.uniform(0.01, 0.05, n))
    if kind == 1:
        return Zonotope(rng.uniform(-0.005, 0.005, n), 0.03 * rng.normal(size=(n, n + 1)) + 0.02 * np.eye(n, n + 1))
    pts = 0.05 * rng.normal(size=(2 * n + 3, n))
    return rc.Polytope.from_vertices(np.vstack([pts, 0.03 * np.eye(n), -0.03 * np.eye(n)]))


def vertices_of(W) -> np.ndarray:
    return np.asarray(W.vertices())


# ------------------------------------------------------------------------------- set algebra
@LAWS
@given(seed=SEEDS, dim=st.sampled_from([2, 3]))
def test_minkowski_sum_adds_support_functions(seed, dim):
    P, Q = polytope(seed, dim), 0.5 * polytope(seed + 1, dim)
    D = directions(seed, dim)
    S = P + Q
    hP = lp_support(P, D)
    close(vertex_support(S, D), hP + lp_support(Q, D))
    # with a zonotope summand (its support in closed form)
    Z = Zonotope(np.ones(dim) * 0.1, np.random.default_rng(seed).normal(size=(dim, dim + 1)) * 0.2)
    close(vertex_support(P + Z.to_polytope(), D), hP + Z.support(D))


@LAWS
@given(seed=SEEDS, dim=st.sampled_from([2, 3]))
def test_pontryagin_difference_then_sum_is_inside(seed, dim):
    P, Q = polytope(seed, dim), 0.2 * polytope(seed + 1, dim)
    Q = Q + (-Q.chebyshev_center()[0])              # centred, so that P - Q is not empty
    R = P - Q
    if R.is_empty():
        return
    back = R + Q                                     # (P - Q) + Q inside P: support on every row of P
    A, b = np.asarray(P.A), np.asarray(P.b)
    assert np.all(vertex_support(back, A) <= b + 1e-7 * (1 + np.abs(b)))
    # and every vertex of R plus every vertex of Q is in P
    pts = (R.vertices()[:, None, :] + Q.vertices()[None, :, :]).reshape(-1, dim)
    assert P.contains(pts, tol=1e-7).all()


@LAWS
@given(seed=SEEDS, dim=st.sampled_from([2, 3]), rows=st.sampled_from([1, 2, 3]))
def test_support_of_a_linear_map(seed, dim, rows):
    P = polytope(seed, dim)
    rng = np.random.default_rng(seed + 2)
    M = rng.normal(size=(rows, dim))
    if seed % 4 == 0 and rows == dim:
        M[-1] = M[0]                                 # singular square map
    image = M @ P
    D = directions(seed, rows)
    close(image.support(D), lp_support(P, D @ M))


@LAWS
@given(seed=SEEDS, dim=st.sampled_from([2, 3, 4]))
def test_h_to_v_to_h_round_trip(seed, dim):
    P = polytope(seed, dim)
    D = directions(seed, dim)
    V = P.vertices()
    back = rc.Polytope.from_vertices(V)
    hP = lp_support(P, D)
    close(lp_support(back, D), hP)
    close(np.max(D @ V.T, axis=1), hP)                          # the vertices span exactly P
    again = rc.Polytope(back.A, back.b).vertices()              # V -> H -> V keeps the vertex set
    assert again.shape[0] == ConvexHull(V).vertices.shape[0]


@LAWS
@given(seed=SEEDS, dim=st.sampled_from([2, 3]))
def test_intersection_and_hull_laws(seed, dim):
    P, Q = polytope(seed, dim), polytope(seed + 11, dim)
    D = directions(seed, dim)
    I = P & Q
    H = hull(P, Q)
    hP, hQ = lp_support(P, D), lp_support(Q, D)
    close(vertex_support(H, D), np.maximum(hP, hQ))             # h of a hull is the max
    assert (I & P).is_subset(I) and I.is_subset(P) and I.is_subset(Q)
    if not I.is_empty():
        assert np.all(vertex_support(I, D) <= np.minimum(hP, hQ) + 1e-7)
    pts = np.random.default_rng(seed).uniform(-4, 4, size=(300, dim))
    np.testing.assert_array_equal(I.contains(pts), P.contains(pts) & Q.contains(pts))
    assert P.is_subset(H) and Q.is_subset(H)
    close(vertex_support(P & P, D), hP)                         # idempotent
    close(vertex_support(hull(P, P), D), hP)


@LAWS
@given(seed=SEEDS)
def test_two_dimensional_minimal_by_clipping_matches_lps(seed):
    """Polytope.minimal in 2-D clips a polygon (no LP); every dropped row is redundant by an LP, every kept
    row supports an edge."""
    rng = np.random.default_rng(seed)
    P = polytope(seed, 2)
    extra = rng.normal(size=(6, 2))                             # rows through vertices and loose rows
    V = P.vertices()
    b_extra = np.max(extra @ V.T, axis=1) * np.where(rng.random(6) < 0.5, 1.0, 1.3)
    Q = rc.Polytope(np.vstack([P.A, extra, P.A[:2]]), np.concatenate([P.b, b_extra, P.b[:2]]))
    Mn = Q.minimal()
    D = directions(seed, 2)
    close(lp_support(Mn, D), lp_support(Q, D))
    A, b = np.asarray(Mn.A), np.asarray(Mn.b)
    for i in range(A.shape[0]):                                 # each kept row is tight on an edge
        others = rc.Polytope(np.delete(A, i, axis=0), np.delete(b, i))
        assert lp_support(others, A[i:i + 1])[0] > b[i] + 1e-9


# ------------------------------------------------------------------------------- invariance
def invariant_problem(seed: int, n: int):
    rng = np.random.default_rng(seed)
    A = stable_matrix(rng, n, rng.uniform(0.5, 0.95))
    m = 2 * n + 2
    N = rng.normal(size=(m, n))
    X = rc.Polytope(N, np.abs(rng.normal(size=m)) + 0.5) & rc.Box(-2 * np.ones(n), 2 * np.ones(n))
    return A, X, disturbance(seed, n)


@SETS
@given(seed=SEEDS, n=st.sampled_from([2, 3]), robust=st.booleans())
def test_maximal_invariant_set_by_lp_and_vertex_propagation(seed, n, robust):
    A, X, W = invariant_problem(seed, n)
    W = W if robust else None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecedeWarning)
        O = maximal_invariant_set(A, X, W)
    if O.is_empty():
        return
    cert = is_invariant(O, A, W)
    assert cert.ok, cert.worst
    V = O.vertices()
    Wv = vertices_of(W) if W is not None else np.zeros((1, n))
    succ = (V @ A.T)[:, None, :] + Wv[None, :, :]               # every vertex with every vertex of W
    assert O.contains(succ.reshape(-1, n), tol=1e-8).all()
    assert X.contains(V, tol=1e-8).all()
    # the same iteration on LPs (one per new row) gives the same set
    H, h, _ = normalize_rows(np.asarray(X.A), np.asarray(X.b))
    ref = _mpi_by_lps(A, H, h, None if W is None else support_function(W), 500, 1e-9)
    D = directions(seed, n)
    close(O.support(D), lp_support(ref, D))


@SETS
@given(seed=SEEDS, n=st.sampled_from([2, 3]), fine=st.booleans())
def test_mrpi_approximation_is_bracketed_by_the_support_series(seed, n, fine):
    rng = np.random.default_rng(seed)
    A = stable_matrix(rng, n, rng.uniform(0.3, 0.8))
    W = disturbance(seed, n)
    eps = {2: (1e-3, 1e-5), 3: (1e-2, 1e-3)}[n][int(fine)]
    E = minimal_invariant_set(A, W, eps)
    s, alpha = rakovic_parameters(A, W, eps)
    D = directions(seed, n, 40)
    Wv = vertices_of(W)
    series = np.zeros(D.shape[0])
    P = np.eye(n)
    for _ in range(s):                                          # sum_{i<s} h_W((A^i)' d), by vertices
        series += np.max(D @ P @ Wv.T, axis=1)
        P = A @ P
    tail = series.copy()
    for _ in range(400):                                        # the whole series: h of the mRPI
        tail += np.max(D @ P @ Wv.T, axis=1)
        P = A @ P
    hE = vertex_support(E, D)                                   # Qhull from E's rows, no LP
    size = float(np.max(np.abs(series)))
    assert np.all(series <= hE + 1e-12 * size)
    np.testing.assert_allclose(hE, series / (1 - alpha), rtol=1e-10, atol=1e-12 * size)
    assert np.all(hE >= tail - 1e-12 * size)                    # contains the mRPI
    assert np.all(hE <= tail + eps * np.abs(D).sum(axis=1) + 1e-12)   # within eps of it
    V = E.vertices()                                            # A E + W inside E, vertex by vertex
    succ = ((V @ A.T)[:, None, :] + Wv[None, :, :]).reshape(-1, n)
    assert E.contains(succ, tol=1e-9 * size).all()
    if E.n_constraints <= 200:
        assert is_invariant(E, A, W, tol=1e-9 * size).ok


def test_box_vertices_used_above_are_exact():
    W = rc.Box([-1, -2], [3, 4])
    expected = np.array(list(itertools.product([-1, 3], [-2, 4])), dtype=float)
    assert sorted(map(tuple, vertices_of(W))) == sorted(map(tuple, expected))
