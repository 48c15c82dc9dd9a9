"""Routes of the checked vertex enumeration (``recede.sets._enumeration``) on small sets with known answers.

Which route answers (a well-posed set comes from Qhull's default up to 4-D and from the joggle first from
5-D, with no fallback), the fallbacks when a route fails (Qhull monkeypatched to fail), the errors on
inputs that must fail, the incidence against a brute-force slack test, duplicate and nearly parallel rows,
sets far from unit size, the polishing of perturbed, merged, duplicated, sliver and infeasible candidates
against the exact vertices, and the helpers that merge points and group rows, against brute force.
References: an exhaustive enumeration (every n-subset of rows, ``chain_cases.exhaustive_vertices``) and
closed forms. Tolerances: vertices to 1e-9 of the set's size, incidence at 1e-9 of it (the enumeration's
own tolerance is ``GEOMETRY_TOL`` = 1e-9; non-tight rows here have slack above 1e-2 of the size).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

import recede as rc
from recede.errors import SolverError
from recede.sets import maximal_invariant_set
from recede.sets import _enumeration as en
from recede.sets._vertex_sets import Degenerate, QhullSet
from sets.chain_cases import exhaustive_vertices, hausdorff

pytestmark = pytest.mark.numerics


# ------------------------------------------------------------------------------------------ the sets
def cube(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.vstack([np.eye(n), -np.eye(n)]), np.ones(2 * n)


def simplex(n: int) -> tuple[np.ndarray, np.ndarray]:
    A = np.vstack([-np.eye(n), np.ones((1, n)) / np.sqrt(n)])
    return A, np.r_[np.zeros(n), 1.0 / np.sqrt(n)]


def cross(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The cross-polytope: 2^n rows, 2^(n-1) tight at each of its 2n vertices."""
    S = np.array(list(itertools.product([-1.0, 1.0], repeat=n))) / np.sqrt(n)
    return S, np.ones(S.shape[0]) / np.sqrt(n)


def pyramid() -> tuple[np.ndarray, np.ndarray]:
    """A square pyramid: its apex is tight on 4 rows in 3-D."""
    A = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0], [0.0, 1.0, 1.0], [0.0, -1.0, 1.0]])
    A /= np.linalg.norm(A, axis=1, keepdims=True)
    return A, np.r_[0.0, A[1:] @ np.array([0.0, 0.0, 1.0])]


def random_polytope(n: int, m: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    N = np.random.default_rng(seed).normal(size=(m, n))
    return N / np.linalg.norm(N, axis=1, keepdims=True), 1.0 + 0.5 * np.random.default_rng(seed + 1).random(m)


def moved_to(A: np.ndarray, b: np.ndarray, t: np.ndarray, scale: float = 1.0):
    """``{scale x + t : A x <= b}``."""
    return A, scale * b + A @ t


def dense(T) -> np.ndarray:
    return np.asarray(T.toarray() if hasattr(T, "toarray") else T, dtype=bool)


def brute_incidence(A: np.ndarray, b: np.ndarray, V: np.ndarray, size: float) -> np.ndarray:
    """The slack test at 1e-9 * size, compared exactly with the code's incidence (at 1e-9 of the size about its
    centre, from its own products): so no slack may lie within a factor 10 of the threshold, where the two
    thresholds (their sizes differ by the centre's shift) or the products' round-off could decide."""
    slack = b[None, :] - V @ A.T
    near = (slack > 1e-10 * size) & (slack < 1e-8 * size)
    assert not near.any(), f"slacks {slack[near]} near the threshold {1e-9 * size:.3g}: the incidence rests on it"
    return slack <= 1e-9 * size


def inside_point(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The mean of the exhaustive vertices: strictly inside a bounded full-dimensional set."""
    return exhaustive_vertices(A, b).mean(axis=0)


def check_enumeration(found, A: np.ndarray, b: np.ndarray, reference: np.ndarray) -> None:
    """The vertices are the reference ones and the incidence is the slack test's."""
    size = float(np.abs(reference).max())
    assert found.vertices.shape == reference.shape
    assert hausdorff(found.vertices, reference) <= 1e-9 * size
    assert found.tight.shape == (reference.shape[0], A.shape[0])
    assert np.array_equal(dense(found.tight), brute_incidence(A, b, found.vertices, size))


LOW = {  # Qhull's default first, and it succeeds
    "square": cube(2), "cube": cube(3), "tesseract": cube(4), "simplex3": simplex(3), "simplex4": simplex(4),
    "random3": random_polytope(3, 14, 0), "random4": random_polytope(4, 18, 2), "octahedron": cross(3),
    "pyramid": pyramid(), "cross4": cross(4)}
HIGH = {  # the joggle first, and it succeeds
    "cube5": cube(5), "simplex5": simplex(5), "random5": random_polytope(5, 22, 4), "cross5": cross(5),
    "cube6": cube(6)}


@pytest.mark.parametrize("name", sorted(LOW) + sorted(HIGH))
def test_well_posed_sets_come_from_the_first_route(name):
    """Each set translated off the origin: the first route's answer, exact, with the slack test's incidence."""
    A, b0 = LOW.get(name) or HIGH[name]
    t = np.linspace(0.3, -0.2, A.shape[1])
    A, b = moved_to(A, b0, t)
    if name == "cross5":                                       # 201376 subsets: the closed form instead
        reference = np.vstack([np.eye(5), -np.eye(5)]) + t
    else:
        reference = exhaustive_vertices(A, b)
    found = en.vertex_enumeration(A, b, reference.mean(axis=0))
    assert found.route == ("qhull" if name in LOW else "qhull-joggled")
    check_enumeration(found, A, b, reference)


class Recorder:
    """HalfspaceIntersection that records the Qhull options of each call and fails for some of them."""

    def __init__(self, fail=()):
        self.calls: list[str | None] = []
        self.fail = set(fail)

    def __call__(self, halfspaces, interior, qhull_options=None):
        self.calls.append(qhull_options)
        if qhull_options in self.fail:
            raise QhullError(f"QH6271 simulated failure of {qhull_options}")
        return HalfspaceIntersection(halfspaces, interior, qhull_options=qhull_options)


@pytest.mark.parametrize("n, kwargs, route, calls", [
    (4, {}, "qhull", [None]),
    (4, {"joggle_first": True}, "qhull-joggled", ["QJ"]),
    (5, {}, "qhull-joggled", ["QJ"]),
    (6, {}, "qhull-joggled", ["QJ"]),
    (5, {"joggle_first": False}, "qhull", [None]),
    (5, {"joggle": False}, "qhull", [None]),
])
def test_the_joggle_comes_first_from_five_dimensions_and_is_qhulls_joggle(monkeypatch, n, kwargs, route, calls):
    rec = Recorder()
    monkeypatch.setattr(en, "HalfspaceIntersection", rec)
    A, b = random_polytope(n, 2 * n + 6, 7)
    found = en.vertex_enumeration(A, b, inside_point(A, b), **kwargs)
    assert (found.route, rec.calls) == (route, calls)
    check_enumeration(found, A, b, exhaustive_vertices(A, b))


def test_a_failed_default_falls_back_to_the_joggle_and_then_to_the_exhaustive_route(monkeypatch):
    A, b = moved_to(*random_polytope(3, 12, 11), np.array([0.1, -0.2, 0.3]))
    reference = exhaustive_vertices(A, b)
    c = reference.mean(axis=0)
    rec = Recorder(fail=[None])
    monkeypatch.setattr(en, "HalfspaceIntersection", rec)
    found = en.vertex_enumeration(A, b, c)
    assert (found.route, rec.calls) == ("qhull-joggled", [None, "QJ"])
    check_enumeration(found, A, b, reference)
    rec = Recorder(fail=[None, "QJ"])
    monkeypatch.setattr(en, "HalfspaceIntersection", rec)
    found = en.vertex_enumeration(A, b, c)
    assert (found.route, rec.calls) == ("exhaustive", [None, "QJ"])
    check_enumeration(found, A, b, reference)


@pytest.mark.parametrize("n", [3, 5])
def test_facet_enumeration_falls_back_to_the_joggle_when_the_merged_hull_fails(monkeypatch, n):
    """Qhull's merged hull of the polar failing (as QH6271 did on the hull of the 6-state set and its
    translate under OpenBLAS's Sandybridge kernels, ``test_enumeration.py``), the joggle answers: the
    polar's route is "qhull-joggled" (not the exhaustive one, which that set had too many subsets for),
    and the facets are Qhull's own (every facet of this cloud is simplicial). Before, facet enumeration
    never joggled: [None] and then the exhaustive route here, SolverError there."""
    X = np.random.default_rng(n).normal(size=(12 * n, n)) + 2.0
    hull = ConvexHull(X)
    real = en.vertex_enumeration
    routes = []

    def recorded(*args, **kwargs):
        out = real(*args, **kwargs)
        routes.append(out.route)
        return out

    rec = Recorder(fail=[None])
    monkeypatch.setattr(en, "HalfspaceIntersection", rec)
    monkeypatch.setattr(en, "vertex_enumeration", recorded)
    A, b, W = en.facet_enumeration(X)
    assert routes == ["qhull-joggled", "qhull-joggled"]      # the polar, then the facets' own vertices
    assert rec.calls == [None, "QJ"] + ([None, "QJ"] if n < 5 else ["QJ"])
    reference = np.unique(np.round(np.column_stack([hull.equations[:, :-1], -hull.equations[:, -1]]), 9),
                          axis=0)
    assert A.shape[0] == reference.shape[0]
    found = np.column_stack([A, b])
    assert hausdorff(found, reference) <= 1e-9 * float(np.abs(reference).max())
    assert np.array_equal(np.sort(np.flatnonzero((W[:, None, :] == X[None, :, :]).all(axis=2).any(axis=0))),
                          np.sort(hull.vertices))


def test_the_joggle_is_skipped_above_its_point_limit(monkeypatch):
    """``MAX_JOGGLE_POINTS`` rows are joggled, one more are not (then the exhaustive route answers)."""
    A, b = cube(3)
    reference = exhaustive_vertices(A, b)
    for limit, route, calls in ((6, "qhull-joggled", [None, "QJ"]), (5, "exhaustive", [None])):
        rec = Recorder(fail=[None])
        monkeypatch.setattr(en, "HalfspaceIntersection", rec)
        monkeypatch.setattr(en, "MAX_JOGGLE_POINTS", limit)
        found = en.vertex_enumeration(A, b, np.zeros(3))
        assert (found.route, rec.calls) == (route, calls)
        check_enumeration(found, A, b, reference)


def test_the_exhaustive_route_has_a_subset_limit_and_the_error_names_each_route(monkeypatch):
    A, b = cube(3)
    monkeypatch.setattr(en, "HalfspaceIntersection", Recorder(fail=[None, "QJ"]))
    monkeypatch.setattr(en, "MAX_SUBSETS", math.comb(6, 3))          # at most: still tried
    assert en.vertex_enumeration(A, b, np.zeros(3)).route == "exhaustive"
    monkeypatch.setattr(en, "MAX_SUBSETS", math.comb(6, 3) - 1)
    with pytest.raises(SolverError) as info:
        en.vertex_enumeration(A, b, np.zeros(3))
    assert "qhull: QH6271 simulated failure of None" in str(info.value)
    assert "qhull-joggled: QH6271 simulated failure of QJ" in str(info.value)
    assert "exhaustive" not in str(info.value)

    def long_failure(*args, **kwargs):
        raise QhullError("QH6271 " + "x" * 300 + "\nsecond line")

    monkeypatch.setattr(en, "HalfspaceIntersection", long_failure)
    with pytest.raises(SolverError) as info:
        en.vertex_enumeration(A, b, np.zeros(3))
    message = str(info.value)
    assert "qhull: QH6271 " + "x" * 113 + ";" in message               # each reason cut to 120 characters
    assert "x" * 114 not in message and "second line" not in message


@pytest.mark.parametrize("n", [3, 5])
def test_an_unbounded_set_fails_every_route_without_a_warning(n):
    """The cube without its row x_0 <= 1: Qhull's default proposes points at infinity (a dual facet through
    the origin; this used to leak numpy's divide-by-zero RuntimeWarning), the joggled proposal fails its
    checks and the exhaustive route ends at an unbounded edge. The invariant sets' vertex route (QhullSet)
    takes the SolverError for "not this route"."""
    A, b = cube(n)
    A, b = A[1:], b[1:]
    with pytest.raises(SolverError) as info:
        en.vertex_enumeration(A, b, np.zeros(n))
    message = str(info.value)
    assert "qhull: a candidate vertex at infinity" in message and "qhull-joggled: " in message
    assert "exhaustive: an edge of a simple vertex is unbounded" in message
    with pytest.raises(Degenerate):
        QhullSet(A, b)


def test_an_unbounded_constraint_set_in_three_dimensions_gives_the_invariant_set_without_a_warning():
    """maximal_invariant_set of a contracting rotation in the unbounded {x_1, x_2 in [-1, 1], x_0 >= -1}:
    its vertex route meets the unbounded set first (it used to warn, divide by zero, from Qhull); the answer
    is the one with a large box added (support values to 1e-9)."""
    Q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))
    A_cl = 0.7 * Q
    H, h = cube(3)
    X = rc.Polytope(H[1:], h[1:])
    O = maximal_invariant_set(A_cl, X)
    boxed = maximal_invariant_set(A_cl, X & rc.Box(-100.0 * np.ones(3), 100.0 * np.ones(3)))
    assert O.is_bounded()
    D = np.random.default_rng(1).normal(size=(12, 3))
    np.testing.assert_allclose(O.support(D), boxed.support(D), atol=1e-9)


@pytest.mark.parametrize("centre", [[1.0, 0.0, 0.0], [0.5, -1.0, 0.2], [2.0, 0.0, 0.0]])
def test_the_centre_must_be_strictly_inside(centre):
    A, b = cube(3)
    with pytest.raises(SolverError, match="strictly inside"):
        en.vertex_enumeration(A, b, np.array(centre))


def test_no_rows_is_an_error():
    with pytest.raises(SolverError, match="strictly inside"):
        en.vertex_enumeration(np.zeros((0, 3)), np.zeros(0), np.zeros(3))


# ------------------------------------------------------------------------- duplicate and parallel rows
@pytest.mark.parametrize("incidence", ["dense", "sparse"])
def test_duplicate_and_nearly_parallel_rows_keep_the_tightest_of_each(monkeypatch, incidence):
    """The cube with an exact copy of x <= 1, a looser y <= 1.5, a copy of z <= 1 + 1e-11 tilted by 1e-13 and a
    tighter -x <= 0.8: the set is the box [-0.8, 1] x [-1, 1]^2; of each group of (numerically) parallel
    rows only the tightest (the first when tied) defines the vertices, and the incidence is the slack test:
    the exact and the tilted copy are tight (to 1e-11), the looser -x <= 1 and y <= 1.5 are not."""
    if incidence == "sparse":
        monkeypatch.setattr(en, "_DENSE", 10)
    A0, b0 = cube(3)
    tilted = np.array([1e-13, 0.0, 1.0]) / np.linalg.norm([1e-13, 0.0, 1.0])
    A = np.vstack([A0, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], tilted, [[-1.0, 0.0, 0.0]]])
    b = np.r_[b0, 1.0, 1.5, 1.0 + 1e-11, 0.8]
    t = np.array([0.2, -0.1, 0.3])
    b = b + A @ t
    reference = np.array(list(itertools.product([-0.8, 1.0], [-1.0, 1.0], [-1.0, 1.0]))) + t
    found = en.vertex_enumeration(A, b, t + [0.1, 0.0, 0.0])
    assert found.route == "qhull"
    assert hausdorff(found.vertices, reference) <= 1e-12
    assert found.tight.shape == (8, 10) and (incidence == "sparse") == hasattr(found.tight, "toarray")
    expected = brute_incidence(A, b, found.vertices, 1.0)
    assert not expected[:, [3, 7]].any() and expected[:, [0, 2, 6, 8, 9]].sum(axis=0).tolist() == [4] * 5
    np.testing.assert_array_equal(expected[:, 6], expected[:, 0])       # the copy of x <= 1
    np.testing.assert_array_equal(expected[:, 8], expected[:, 2])       # the tilted copy of z <= 1
    assert np.array_equal(dense(found.tight), expected)


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("eps", [1e-11, 1e-12, 1e-13])
def test_nearly_parallel_copies_of_every_row_change_nothing(n, eps):
    """The cube with three copies of each row, tilted and moved by about ``eps``: left in, they make Qhull
    propose duplicated vertices (3-D, 4-D), fail over to the exhaustive route or fail every route (5-D);
    the set is the cube to ``eps``, so the answer is its 2^n corners from the first route, each marked on
    n groups of copies (each copy within 1e-9 of the vertex marked, as the slack test says)."""
    rng = np.random.default_rng(n)
    A0, b0 = cube(n)
    copies = [A0 + eps * rng.normal(size=A0.shape) for _ in range(3)]
    A = np.vstack([A0] + [C / np.linalg.norm(C, axis=1, keepdims=True) for C in copies])
    b = np.concatenate([b0] + [b0 + eps * rng.random(2 * n) for _ in range(3)])
    found = en.vertex_enumeration(A, b, np.zeros(n))
    assert found.route == ("qhull" if n < 5 else "qhull-joggled")
    corners = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
    assert found.vertices.shape == corners.shape and hausdorff(found.vertices, corners) <= 1e-9
    T = dense(found.tight)
    assert T.shape == (2 ** n, 8 * n) and np.array_equal(T, brute_incidence(A, b, found.vertices, 1.0))
    groups = np.arange(8 * n) % (2 * n)                    # row i is a copy of cube row i mod 2n
    assert all(len(set(groups[T[k]])) == n for k in range(2 ** n))


# ------------------------------------------------------------------------------- sizes far from one
@pytest.mark.parametrize("scale", [1e-11, 1e-6, 1e6])
@pytest.mark.parametrize("name", ["cube", "pyramid", "random3"])
def test_sets_far_from_unit_size(name, scale):
    A, b0 = LOW[name]
    A, b = moved_to(A, b0, np.array([0.3, -0.2, 0.1]) * scale, scale)
    reference = exhaustive_vertices(A, b)
    found = en.vertex_enumeration(A, b, reference.mean(axis=0))
    assert found.route == "qhull"
    check_enumeration(found, A, b, reference)


@pytest.mark.parametrize("scale", [1e-6, 1.0, 1e6])
def test_the_exhaustive_route_marks_the_rows_the_slack_test_marks(monkeypatch, scale):
    monkeypatch.setattr(en, "HalfspaceIntersection", Recorder(fail=[None, "QJ"]))
    A, b0 = pyramid()
    A, b = moved_to(A, b0, np.array([0.3, -0.2, 0.1]) * scale, scale)
    reference = exhaustive_vertices(A, b)
    found = en.vertex_enumeration(A, b, reference.mean(axis=0))
    assert found.route == "exhaustive"
    check_enumeration(found, A, b, reference)


def test_moved_vertices_are_checked_when_the_set_is_too_large_to_check_all(monkeypatch):
    """Above ``_FULL_CHECK`` vertex-row pairs (up to 4-D) only the vertices polishing moved are checked
    against every row: one moved 1e-7 of the size out of the set (too little for the edge walk to see)
    must still be rejected, so the answer comes from the exhaustive route and satisfies every row."""
    real_polish = en.polish

    def push_one_out(A, s, X, facets):
        V, T, moved = real_polish(A, s, X, facets)
        V = V.copy()
        V[0] += 1e-7 * float(np.max(s)) * V[0] / np.linalg.norm(V[0])
        return V, T, moved | (np.arange(V.shape[0]) == 0)

    monkeypatch.setattr(en, "polish", push_one_out)
    monkeypatch.setattr(en, "_FULL_CHECK", 0)
    A, b = random_polytope(3, 12, 13)
    reference = exhaustive_vertices(A, b)
    found = en.vertex_enumeration(A, b, reference.mean(axis=0))
    assert found.route == "exhaustive"
    check_enumeration(found, A, b, reference)


# ------------------------------------------------------------------------------------------ polishing
def rotated(A: np.ndarray, b: np.ndarray, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    Q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(A.shape[1], A.shape[1])))
    return A @ Q.T, b


def exact_candidates(A: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, list[list[int]]]:
    """The vertices of ``{x : A x <= s}`` and each one's tight rows (a merged dual facet when more than n)."""
    V = exhaustive_vertices(A, s)
    size = float(np.abs(V).max())
    tight = s[None, :] - V @ A.T <= 1e-9 * size
    return V, [list(np.flatnonzero(row)) for row in tight]


def perturbed(V: np.ndarray, size: float, amount: float, seed: int = 0) -> np.ndarray:
    """V moved by exactly ``amount * size`` (inf-norm) in a random direction per row."""
    D = np.random.default_rng(seed).normal(size=V.shape)
    return V + amount * size * D / np.abs(D).max(axis=1, keepdims=True)


def check_polished(A, s, out, V, facets, moved_expected, tol=1e-12):
    Vp, T, moved = out
    size = float(np.abs(V).max())
    assert Vp.shape == V.shape
    assert np.max(np.abs(Vp - V)) <= tol * size              # each candidate solved again from its rows
    T_expected = np.zeros((V.shape[0], A.shape[0]), dtype=bool)
    for k, rows in enumerate(facets):
        T_expected[k, rows] = True
    assert np.array_equal(dense(T), T_expected)
    assert moved.tolist() == list(moved_expected)


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
@pytest.mark.parametrize("amount", [0.0, 1e-11, 1e-8, 1e-5])
@pytest.mark.parametrize("name", ["random3", "pyramid", "octahedron", "cube"])
def test_polish_solves_each_candidate_from_its_rows(name, amount, scale):
    """Candidates off the exact vertices by ``amount`` of the size (below 1e-6 the correction is a solve,
    above it an SVD), simplicial or merged (the pyramid's apex, every octahedron vertex), at three scales:
    back on the vertices to rounding, with their rows, and flagged as moved when above 1e-9 of the size."""
    A, b = rotated(*LOW[name])
    s = scale * b
    V, facets = exact_candidates(A, s)
    size = float(np.abs(V).max())
    X = perturbed(V, size, amount)
    out = en.polish(A, s, X, facets)
    check_polished(A, s, out, V, facets, [amount > 1e-9] * V.shape[0])


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_polish_merges_the_candidates_of_one_vertex(scale):
    """A joggled hull proposes the pyramid's apex twice (two triangles of its square dual facet) and a
    cube vertex twice: one vertex each, tight on the union of their rows, moved if either candidate was."""
    A, b = rotated(*pyramid())
    s = scale * b
    V, facets = exact_candidates(A, s)
    size = float(np.abs(V).max())
    apex = int(np.flatnonzero([len(f) == 4 for f in facets])[0])
    X = perturbed(V, size, 1e-11)
    f4 = facets[apex]
    Xs = [X[k] for k in range(V.shape[0]) if k != apex] + [perturbed(V[apex:apex + 1], size, 1e-11, 1)[0],
                                                           perturbed(V[apex:apex + 1], size, 1e-8, 2)[0]]
    Fs = [facets[k] for k in range(V.shape[0]) if k != apex] + [f4[:3], [f4[0], f4[2], f4[3]]]
    Xs.insert(1, perturbed(V[0:1], size, 1e-11, 3)[0])      # a second, unmoved candidate of vertex 0
    Fs.insert(1, facets[0])
    order = [k for k in range(V.shape[0]) if k != apex] + [apex]
    out = en.polish(A, s, np.array(Xs), Fs)
    check_polished(A, s, out, V[order], [facets[k] for k in order], [False] * (V.shape[0] - 1) + [True])


def sliced_cube(scale: float, e: float) -> tuple[np.ndarray, np.ndarray]:
    """The cube with two rows tight along its edge x = y = 1 to ``e``, rotated.

    Rows 6 and 7 are ``(x + k y + e z) / |(1, k, e)| <= (1 + k + e / 2) / |(1, k, e)|`` (k = 1, 2): with
    x <= 1 and y <= 1 they meet the edge at z = 1/2 at an angle of about e. The smallest singular value of
    rows 0, 1, 6 is e / 2 (the others sqrt 2 and 1), that of rows 0, 1, 6, 7 is 0.51 e (1.72 and 1.03):
    for e below 2.8e-10 (2.9e-10) both are dependent to ``_RANK`` = 1e-10 of the largest, and that point is
    no vertex (the exhaustive reference, which needs condition numbers below 1e10, does not list it)."""
    A, b = cube(3)
    rows = np.array([[1.0, 1.0, e], [1.0, 2.0, e]])
    norms = np.linalg.norm(rows, axis=1)
    A = np.vstack([A, rows / norms[:, None]])
    return rotated(A, scale * np.r_[b, (np.array([2.0, 3.0]) + 0.5 * e) / norms])


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
@pytest.mark.parametrize("amount", [1e-11, 1e-5])
@pytest.mark.parametrize("sliver", [[0, 1, 6], [0, 1, 6, 7]])
@pytest.mark.parametrize("facet_kind", ["merged", "simplicial"])
@pytest.mark.parametrize("e", [1e-13, 2.4e-12, 2.4e-11])
def test_polish_drops_slivers_and_keeps_a_sound_candidate_of_each_vertex(e, facet_kind, sliver, scale, amount):
    """Candidates on rows of numerical rank 2 (the sliced cube's x <= 1, y <= 1 and one or both slices,
    which meet along an edge) are no vertices, wherever the exact solve of those rows would put them: alone
    (mid-edge) they go; one within the tolerance of a vertex joins it (its rows too), and the vertex is
    represented by its sound candidate. The ends of the edge are proposed with their 5 rows (a merged dual
    facet) or, as from a joggled hull, with 3 (then, with the 3-row sliver, every candidate is simplicial).
    The sliver at the end is placed just across a cell of the tolerance grid from it: ill-conditioned
    candidates must be clustered. With e = 2.4e-12 the smallest singular value is 0.85e-12 (0.71e-12) of
    the largest and 1.2e-12 of the second; with e = 2.4e-11, 0.85e-11 (0.71e-11): such rows were sound
    while ``_RANK`` was 1e-12, below the 1e-10 under which polish takes no correction, so the mid-edge
    sliver stayed as a vertex (as a joggled sliver 1e-12 from dependent did in the back-check of the 6-state
    hull, 0.04 of the size from every vertex)."""
    A, s = sliced_cube(scale, e)
    V, facets = exact_candidates(A, s)
    size = float(np.abs(V).max())
    assert sorted(len(f) for f in facets) == [3] * 6 + [5] * 2
    if facet_kind == "simplicial":
        facets = [[i for i in f if i < 6] for f in facets]
    ends = [k for k, f in enumerate(facets) if {0, 1} < set(f)]
    top = ends[0]
    mid = 0.5 * (V[ends[0]] + V[ends[1]])
    along = np.cross(A[0], A[1])                             # the edge's direction: the sliver's rows cannot fix it
    cell = en.GEOMETRY_TOL * max(float(np.max(s)), size)     # polish's grid and cluster radius
    j = int(np.argmax(np.abs(along)))
    c = V[top, j] / cell
    target = np.floor(c) + 0.5 + (0.05 if np.floor(c) + 0.5 > c else -0.05)   # just across a cell boundary
    near_top = V[top] + (target - c) * cell / along[j] * along
    assert 0 < np.max(np.abs(near_top - V[top])) < 0.6 * cell
    X = perturbed(V, size, amount)
    Xs = [mid + 0.3 * size * amount * along] + list(X) + [near_top]
    Fs = [sliver] + facets + [sliver]
    out = en.polish(A, s, np.array(Xs), Fs)
    union = [sorted(set(f) | set(sliver)) if k == top else f for k, f in enumerate(facets)]
    moved = [amount > 1e-9] * V.shape[0]
    check_polished(A, s, out, V, union, moved, tol=1e-12 + 2 * e)    # the edge's ends are defined to e


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e4])
def test_polish_drops_a_candidate_it_moves_off_the_set(scale):
    """The cube with its corner (1, 1, 1) cut off: a candidate near the old corner on x, y, z <= 1 is
    solved to the corner, which violates the cut; it goes, the 10 vertices stay."""
    A0, b0 = cube(3)
    A, b = rotated(np.vstack([A0, np.ones((1, 3)) / np.sqrt(3)]), np.r_[b0, 2.5 / np.sqrt(3)])
    s = scale * b
    V, facets = exact_candidates(A, s)
    size = float(np.abs(V).max())
    assert V.shape[0] == 10
    corner = np.linalg.solve(A[:3], s[:3])
    Xs = np.vstack([perturbed(corner[None], size, 1e-7), perturbed(V, size, 1e-11)])
    out = en.polish(A, s, Xs, [[0, 1, 2]] + facets)
    check_polished(A, s, out, V, facets, [False] * 10)


def test_polish_rejects_missing_or_short_candidates():
    A, s = cube(3)
    with pytest.raises(en.EnumerationError, match="no candidate"):
        en.polish(A, s, np.zeros((0, 3)), [])
    V, facets = exact_candidates(A, s)
    with pytest.raises(en.EnumerationError, match="fewer than n"):
        en.polish(A, s, V, [facets[0][:2]] + facets[1:])


# --------------------------------------------------------------------------- merging and grouping
def brute_clusters(P: np.ndarray, radius: float) -> list[int]:
    """Cluster label per point (transitive closure of inf-norm distance < radius), by first appearance."""
    k = P.shape[0]
    label = list(range(k))
    for i, j in itertools.combinations(range(k), 2):
        if np.max(np.abs(P[i] - P[j])) <= radius:
            a, c = label[i], label[j]
            label = [min(a, c) if x in (a, c) else x for x in label]
    first = {}
    return [first.setdefault(x, len(first)) for x in label]


@pytest.mark.parametrize("n", [1, 2, 3])
def test_merge_points_keeps_the_first_of_each_inf_norm_cluster(n):
    r = 1e-3
    base = np.zeros(n)
    diag = 0.9 * r * np.ones(n)                                # inf-norm 0.9 r (2-norm above r from 2-D)
    P = np.array([base, base + 5.0, diag, base + 5.0 + 0.5 * r, 2 * diag, base - 3.0])  # a chain 0-2-4
    expected = [0, 1, 5]
    assert brute_clusters(P, r) == [0, 1, 0, 1, 0, 2]
    assert np.array_equal(en.merge_points(P, r), P[expected])
    assert np.array_equal(en.merge_points(P[:2], r), P[:2])                    # all apart
    assert np.array_equal(en.merge_points(P[[0, 2]], r), P[[0]])               # one pair
    assert np.array_equal(en.merge_points(P[[0, 2, 5]], r), P[[0, 5]])         # the last point alone
    assert np.array_equal(en.merge_points(P[[5, 0, 2]], r), P[[5, 0]])
    assert np.array_equal(en.merge_points(P[:1], r), P[:1])
    assert en.merge_points(P[:0], r).shape == (0, n)


def test_clusters_label_transitively_and_say_when_all_are_apart():
    rng = np.random.default_rng(5)
    for k, n in ((2, 1), (7, 2), (40, 3), (40, 8)):
        P = np.round(rng.random((k, n)) * 6) / 4                # many pairs within 0.3 in inf-norm
        label = en._clusters(P, 0.3)
        expected = brute_clusters(P, 0.3)
        if len(set(expected)) == k:
            assert label is None
        else:
            assert label is not None and label.shape == (k,)
            first: dict[int, int] = {}
            assert [first.setdefault(int(x), len(first)) for x in label] == expected
    assert en._clusters(np.array([[0.0, 0.0], [1.0, 1.0]]), 0.3) is None
    # repeated and nearly repeated points (within 1e-7, far inside one cell of the radius / 1024 grid, or
    # just across a cell boundary) are one cluster with their lattice neighbours, as brute force says
    Q = np.round(rng.random((30, 3)) * 6) / 4
    P = np.vstack([Q, Q + 1e-7 * rng.normal(size=Q.shape), Q[:6]])
    P[-1] = np.floor(P[0] / (0.3 / 1024)) * (0.3 / 1024) - 1e-9       # just below P[0]'s cell
    P = P[rng.permutation(P.shape[0])]
    label = en._clusters(P, 0.3)
    first = {}
    assert label is not None and [first.setdefault(int(x), len(first)) for x in label] == brute_clusters(P, 0.3)
    assert en._clusters(np.vstack([P[:1], P[:1]]), 0.3).tolist() == [0, 0]   # two equal points: one cell


def brute_group(Q: np.ndarray) -> tuple[list[int], list[int]]:
    seen: dict[tuple, int] = {}
    label = [seen.setdefault(tuple(row), len(seen)) for row in Q.tolist()]
    first = [label.index(g) for g in range(len(seen))]
    return label, first


@pytest.mark.parametrize("columns", [1, 2, 3, 5])
def test_group_rows_labels_by_first_appearance(columns):
    rng = np.random.default_rng(columns)
    for k in (0, 1, 2, 3, 17, 200):
        for spread in (2, 5, 1000):
            Q = rng.integers(-spread, spread, size=(k, columns)).astype(float)
            label, first = en.group_rows(Q)
            expected_label, expected_first = brute_group(Q)
            assert label.tolist() == expected_label and first.tolist() == expected_first
            assert label.dtype == np.intp and first.dtype == np.intp
