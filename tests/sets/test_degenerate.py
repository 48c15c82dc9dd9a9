"""Degenerate inputs of the invariant-set functions and of the vertex route behind them.

Each case is either handled correctly (checked against the LP route or a closed form) or rejected with a
RecedeError naming the argument: empty, lower-dimensional and unbounded constraint sets, duplicate and zero
rows, nilpotent and unstable loops, disturbance sets without interior, non-finite data.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, RecedeWarning, SolverError
from recede.sets import is_invariant, maximal_invariant_set, minimal_invariant_set
from recede.sets._invariance import _mpi_by_lps, _mpi_by_vertices
from recede.sets._polytope_ops import EmptySetError
from recede.sets._reachability import normalize_rows, support_function
from recede.sets._vertex_sets import Degenerate, Polygon, QhullSet, vertex_set

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

A2 = np.array([[0.5, 0.2], [-0.1, 0.6]])
D2 = np.vstack([np.eye(2), -np.eye(2), np.random.default_rng(0).normal(size=(30, 2))])


def lp_route(A, X, W=None):
    H, h, _ = normalize_rows(np.asarray(X.A), np.asarray(X.b))
    return _mpi_by_lps(A, H, h, None if W is None else support_function(W), 500, 1e-9)


# ------------------------------------------------------------------------------- vertex sets
def test_polygon_clips_exactly_and_reports_its_facets():
    A = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0], [1.0, 1.0], [2.0, 0.0]])
    A = A / np.linalg.norm(A, axis=1, keepdims=True)
    b = np.array([1.0, 1.0, 1.0, 1.0, 1.5, 1.5, 2.0]) / np.array([1, 1, 1, 1, np.sqrt(2), np.sqrt(2), 2])
    P = Polygon(A, b)
    V = P.vertices
    expected = {(1.0, -1.0), (1.0, 0.5), (0.5, 1.0), (-1.0, 1.0), (-1.0, -1.0)}
    assert {tuple(np.round(v, 12)) for v in V} == expected
    assert set(P.facets().tolist()) == {0, 1, 2, 3, 4}           # the duplicate (5) and x <= 1 twice (6) go
    P.add(np.array([[0.0, 1.0]]), np.array([2.0]))               # a redundant row changes nothing
    assert len(P.vertices) == 5
    with pytest.raises(EmptySetError):
        P.add(np.array([[1.0, 0.0]]), np.array([-2.0]))


def test_polygon_detects_unbounded_and_lower_dimensional_sets():
    with pytest.raises(Degenerate):
        Polygon(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]), np.array([1.0, 1.0, 1.0]))  # a strip
    with pytest.raises(Degenerate):                              # the segment x1 = 0, |x2| <= 1
        Polygon(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.array([0.0, 0.0, 1.0, 1.0]))
    assert vertex_set(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]]), np.ones(3)) is None


def test_qhull_set_matches_the_box_and_recentres():
    A = np.vstack([np.eye(3), -np.eye(3)])
    S = QhullSet(A, np.r_[3.0, 3.0, 3.0, -1.0, -1.0, -1.0])      # [1, 3]^3: the origin is outside
    assert len(S.vertices) == 8 and set(S.facets().tolist()) == set(range(6))
    S.add(np.array([[1.0, 1.0, 1.0]]) / np.sqrt(3), np.array([7.0]) / np.sqrt(3))
    np.testing.assert_allclose(np.max(S.vertices @ np.ones(3)), 7.0, atol=1e-12)
    with pytest.raises(EmptySetError):
        S.add(np.array([[1.0, 0.0, 0.0]]), np.array([0.0]))
    with pytest.raises(Degenerate):                              # a square in 3-D has no interior
        QhullSet(A, np.r_[1.0, 1.0, 0.0, 1.0, 1.0, 0.0])


# ----------------------------------------------------------------------- maximal_invariant_set
def test_empty_constraint_set_gives_the_empty_set_with_a_warning():
    X = rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [-1.0, 0.0])     # x1 <= -1 and x1 >= 0
    with pytest.warns(RecedeWarning, match="empty"):
        O = maximal_invariant_set(A2, X)
    assert O.is_empty()
    zero = rc.Polytope([[0.0, 0.0], [1.0, 0.0]], [-1.0, 1.0])   # a zero row 0 <= -1
    with pytest.warns(RecedeWarning, match="empty"):
        assert maximal_invariant_set(A2, zero).is_empty()


def test_disturbance_too_large_gives_the_empty_set():
    with pytest.warns(RecedeWarning, match="empty"):
        O = maximal_invariant_set(A2, rc.Box([-1, -1], [1, 1]), rc.Box([-2, -2], [2, 2]))
    assert O.is_empty()


def test_duplicate_zero_and_infinite_rows_do_not_change_the_set():
    X = rc.Box([-1, -2], [1, 2])
    ref = maximal_invariant_set(A2, X)
    A = np.vstack([X.A, X.A, np.zeros((1, 2)), [[1.0, 1.0]]])
    b = np.concatenate([X.b, X.b, [0.5], [np.inf]])
    O = maximal_invariant_set(A2, rc.Polytope(A, b))
    np.testing.assert_allclose(O.support(D2), ref.support(D2), atol=1e-12)
    assert O.n_constraints == ref.n_constraints


def test_unbounded_constraint_set_uses_the_lp_route():
    """A strip |x1| <= 1 for a loop that rotates: the vertex route does not apply (unbounded X); the LP
    route finds the bounded invariant set, the same as with a large box added."""
    A = 0.8 * np.array([[np.cos(1.0), -np.sin(1.0)], [np.sin(1.0), np.cos(1.0)]])
    strip = rc.Polytope([[1.0, 0.0], [-1.0, 0.0]], [1.0, 1.0])
    H, h, _ = normalize_rows(np.asarray(strip.A), np.asarray(strip.b))
    assert _mpi_by_vertices(A, H, h, None, 500, 1e-9) is None
    O = maximal_invariant_set(A, strip)
    assert O.is_bounded()
    boxed = maximal_invariant_set(A, strip & rc.Box([-100, -100], [100, 100]))
    np.testing.assert_allclose(O.support(D2), boxed.support(D2), atol=1e-9)
    assert is_invariant(O, A).ok


def test_lower_dimensional_constraint_set():
    """X a segment on an invariant line: the vertex route declines, the LP route keeps the segment."""
    A = np.diag([0.5, 0.7])
    X = rc.Polytope([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]], [0.0, 0.0, 1.0, 1.0])
    O = maximal_invariant_set(A, X)
    np.testing.assert_allclose(O.support(np.eye(2)), [1.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(O.support(-np.eye(2)), [1.0, 0.0], atol=1e-9)


def test_nilpotent_loop_is_finitely_determined():
    """A_cl = [[0, 1], [0, 0]]: A^2 = 0, so rows H A^t vanish (zero rows) from t = 2."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    X = rc.Box([-1, -1], [1, 1])
    O = maximal_invariant_set(A, X, rc.Box([-0.1, -0.1], [0.1, 0.1]))
    ref = lp_route(A, X, rc.Box([-0.1, -0.1], [0.1, 0.1]))
    np.testing.assert_allclose(O.support(D2), ref.support(D2), atol=1e-12)
    assert is_invariant(O, A, rc.Box([-0.1, -0.1], [0.1, 0.1])).ok
    with pytest.warns(RecedeWarning, match="empty"):            # zero rows 0 <= 1 - 1.2 after two steps
        maximal_invariant_set(A, X, rc.Box([-0.6, -0.6], [0.6, 0.6]))


def test_unstable_loop_is_not_finitely_determined():
    """x1 grows by 1.1 per step: the maximal invariant set is the segment x1 = 0, reached only in the limit;
    with a disturbance on x1 nothing stays in X."""
    A = np.array([[1.1, 0.0], [0.0, 0.5]])
    with pytest.raises(SolverError, match="spectral radius of A_cl = 1.1"):
        maximal_invariant_set(A, rc.Box([-1, -1], [1, 1]), max_iterations=50)
    with pytest.warns(RecedeWarning, match="empty"):
        maximal_invariant_set(A, rc.Box([-1, -1], [1, 1]), rc.Box([-0.01, -0.01], [0.01, 0.01]))


def test_bad_arguments_name_themselves():
    X = rc.Box([-1, -1], [1, 1])
    with pytest.raises(InvalidParameterError, match="A_cl of maximal_invariant_set"):
        maximal_invariant_set([[np.nan, 0], [0, 0.5]], X)
    with pytest.raises(DimensionError, match="A_cl of maximal_invariant_set"):
        maximal_invariant_set(np.eye(3) * 0.5, X)
    with pytest.raises(DimensionError, match="W has dimension 3"):
        maximal_invariant_set(A2, X, rc.Box(-np.ones(3), np.ones(3)))
    with pytest.raises(InvalidParameterError, match="max_iterations"):
        maximal_invariant_set(A2, X, max_iterations=0)


# ----------------------------------------------------------------------- minimal_invariant_set
def test_minimal_invariant_set_rejects_degenerate_disturbances():
    with pytest.raises(InvalidParameterError, match="origin in its interior"):
        minimal_invariant_set(A2, rc.Box([0.0, -1.0], [1.0, 1.0]))            # origin on the boundary
    with pytest.raises(InvalidParameterError, match="origin in its interior"):
        minimal_invariant_set(A2, rc.Box([-1.0, 0.0], [1.0, 0.0]))            # a segment
    with pytest.raises(InvalidParameterError, match="strictly stable"):
        minimal_invariant_set(np.eye(2), rc.Box([-1, -1], [1, 1]))
    with pytest.raises(InvalidParameterError, match="epsilon"):
        minimal_invariant_set(A2, rc.Box([-1, -1], [1, 1]), 0.0)
    with pytest.raises(InvalidParameterError, match="epsilon"):
        minimal_invariant_set(A2, rc.Box([-1, -1], [1, 1]), np.nan)


def test_minimal_invariant_set_with_a_singular_loop_and_a_polygon():
    """A rank-one loop maps W onto segments: the 2-D polygon route takes both normals of every edge."""
    A = np.array([[0.5, 0.5], [0.0, 0.0]])
    W = rc.Polytope.from_vertices([[0.1, 0.0], [0.0, 0.1], [-0.1, -0.05], [0.05, -0.1]])
    E = minimal_invariant_set(A, W, 1e-6)
    Wv = W.vertices()
    series = np.zeros(D2.shape[0])
    P = np.eye(2)
    for _ in range(80):
        series += np.max(D2 @ P @ Wv.T, axis=1)
        P = A @ P
    hE = E.support(D2)
    assert np.all(hE >= series - 1e-12) and np.all(hE <= series + 1e-6 * np.abs(D2).sum(axis=1))


def test_minimal_invariant_set_of_a_biased_disturbance():
    """W = [-0.05, 0.15] x [-0.1, 0.1] does not have the origin at its centre: F_s is shifted."""
    W = rc.Box([-0.05, -0.1], [0.15, 0.1])
    E = minimal_invariant_set(A2, W, 1e-6)
    centre = np.linalg.solve(np.eye(2) - A2, [0.05, 0.0])        # the fixed point of x = A x + c
    np.testing.assert_allclose(0.5 * (E.support(np.eye(2)) - E.support(-np.eye(2))), centre, atol=1e-5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert is_invariant(E, A2, W).ok


# ------------------------------------------------------------------------------- incidence
@pytest.mark.parametrize("n", [3, 5])
def test_incidence_marks_weakly_redundant_and_repeated_rows(n):
    """``Enumeration.tight`` is the slack test: a row touching the set in a lower face (``x1 + x2 <= 2`` on
    the cube) and a repeated row are tight at every vertex they pass through, not only where they happen to
    define Qhull's candidate (before, 3 of the 8 vertices on the face in 5-D, and none for the repeat)."""
    from recede.sets._enumeration import vertex_enumeration

    A = np.vstack([np.eye(n), -np.eye(n), np.r_[1.0, 1.0, np.zeros(n - 2)], np.eye(n)[:1]])
    b = np.r_[np.ones(2 * n), 2.0, 1.0]
    norms = np.linalg.norm(A, axis=1)
    A, b = A / norms[:, None], b / norms
    centre = np.full(n, 0.1)
    found = vertex_enumeration(A, b, centre)
    T = found.tight.toarray() if hasattr(found.tight, "toarray") else np.asarray(found.tight)
    slack = b - found.vertices @ A.T
    assert found.vertices.shape == (2 ** n, n)
    np.testing.assert_array_equal(T, slack <= 1e-9)        # exact data: tight rows have slack ~1e-16
    assert T[:, 2 * n].sum() == 2 ** (n - 2)                # the face x1 = x2 = 1
    np.testing.assert_array_equal(T[:, -1], T[:, 0])        # the repeat of x1 <= 1
    P = rc.Polytope(A, b)
    assert P.minimal().n_constraints == 2 * n
    assert P.volume() == pytest.approx(2.0 ** n, rel=1e-9)
