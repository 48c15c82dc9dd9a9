"""Polytope.volume from 5 to 8 dimensions (``recede.sets._volume``): closed forms, Monte Carlo, pycddlib + Qhull.

From 5-D the volume is an exact pulling decomposition over the faces of the verified vertex set; before it,
Qhull's ConvexHull of the vertices raised (QH6271) or ran for minutes on the 6- and 8-state chains.
"""

import itertools
import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import recede as rc
from recede.sets import Polytope

from sets.chain_cases import chain_mrpi, two_way_six_state


def rotation(n: int, seed: int) -> np.ndarray:
    Q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(n, n)))
    return Q


@pytest.mark.parametrize("n", [5, 6, 7, 8])
def test_closed_forms(n):
    """Rotated boxes (product of the sides), simplices (1/n!), cross-polytopes (2^n/n!), as plain rows."""
    lo, hi = -np.arange(1, n + 1) / n, np.linspace(0.5, 2.0, n)
    box = rotation(n, n) @ rc.Box(lo, hi)                 # a Polytope, not a Box: no closed form inside
    assert type(box) is Polytope
    assert box.volume() == pytest.approx(np.prod(hi - lo), rel=1e-10)
    simplex = Polytope(np.vstack([-np.eye(n), np.ones((1, n))]), np.r_[np.zeros(n), 1.0])
    assert simplex.volume() == pytest.approx(1 / math.factorial(n), rel=1e-10)
    if n <= 6:
        signs = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
        cross = Polytope(signs @ rotation(n, 2 * n).T, np.ones(signs.shape[0]))
        assert cross.volume() == pytest.approx(2.0 ** n / math.factorial(n), rel=1e-10)


def monte_carlo_volume(P: Polytope, samples: int, seed: int) -> tuple[float, float]:
    """Hit-or-miss estimate in the bounding box, and its standard deviation."""
    lo, hi = -P.support(-np.eye(P.dim)), P.support(np.eye(P.dim))
    X = np.random.default_rng(seed).uniform(lo, hi, size=(samples, P.dim))
    frac = float(np.mean(np.all(X @ P.A.T <= P.b, axis=1)))
    box = float(np.prod(hi - lo))
    return frac * box, math.sqrt(frac * (1 - frac) / samples) * box


def test_six_state_two_way_chain_volume():
    """Used to raise SolverError (QH6271). Checked against Qhull's ConvexHull of the exhaustive vertex list
    (which goes through on that list) and a Monte Carlo estimate within 5 standard deviations."""
    A, b, V = two_way_six_state()
    P = Polytope(A, b)
    vol = P.volume()
    reference = ConvexHull(V).volume
    assert vol == pytest.approx(reference, rel=1e-9)
    estimate, sigma = monte_carlo_volume(P, 200_000, 0)
    assert abs(vol - estimate) <= 5 * sigma


def test_eight_state_chain_volume_against_monte_carlo():
    """Used to run for minutes (Qhull's ConvexHull in 8-D). Monte Carlo: 400 000 samples, 5 sigma."""
    P = chain_mrpi(4)
    vol = P.volume()
    estimate, sigma = monte_carlo_volume(P, 400_000, 1)
    assert sigma < 0.02 * estimate            # the check is informative: better than 2 % per sigma
    assert abs(vol - estimate) <= 5 * sigma


def test_volume_is_invariant_under_rotation_and_scaling():
    P = chain_mrpi(3)
    base = P.volume()
    Q = rotation(6, 11)
    assert (Q @ P).volume() == pytest.approx(base, rel=1e-9)
    assert (2.0 * P).volume() == pytest.approx(64.0 * base, rel=1e-9)


def test_volume_agrees_with_pycddlib_and_qhull():
    """pycddlib-standalone's vertices of the 6-state chain (correct there), then Qhull's ConvexHull volume."""
    cdd = pytest.importorskip("cdd")
    P = chain_mrpi(3)
    A, b = np.asarray(P.A), np.asarray(P.b)
    mat = cdd.matrix_from_array(np.column_stack([b, -A]), rep_type=cdd.RepType.INEQUALITY)
    gen = np.array(cdd.copy_generators(cdd.polyhedron_from_matrix(mat)).array, dtype=float)
    assert P.volume() == pytest.approx(ConvexHull(gen[:, 1:]).volume, rel=1e-9)


def test_four_dimensional_fallback_when_qhull_fails(monkeypatch):
    """Up to 4-D the volume is Qhull's; when Qhull raises, the face decomposition gives the same number."""
    P = chain_mrpi(2, both=True, v_max=2.0)
    expected = P.volume()
    import scipy.spatial

    def broken(*args, **kwargs):
        raise scipy.spatial.QhullError("QH6271 simulated failure")

    Q = Polytope(P.A, P.b)
    Q.vertices()
    monkeypatch.setattr(scipy.spatial, "ConvexHull", broken)
    assert Q.volume() == pytest.approx(expected, rel=1e-10)


# ----------------------------------------------------------------------------- the decomposition's branches
def hull_polytope(points: np.ndarray) -> Polytope:
    """The hull of points as a plain Polytope (facet rows from Qhull, vertices enumerated by recede)."""
    eq = ConvexHull(points).equations
    return Polytope(eq[:, :-1], -eq[:, -1])


def broken_qhull(*args, **kwargs):
    import scipy.spatial

    raise scipy.spatial.QhullError("QH6271 simulated failure")


@pytest.mark.parametrize("n", [2, 3, 4])
def test_volume_without_qhull(monkeypatch, n):
    """Qhull failing everywhere (Polytope.volume's call and the decomposition's 3-faces): the recursion ends
    in the shoelace formula (polygons of 4 to 12 vertices) or a determinant, and gives Qhull's own volume of
    the same vertices to 1e-10 relative (boxes: the product of the sides)."""
    import scipy.spatial

    from recede.sets import _volume

    rng = np.random.default_rng(40 + n)
    cases = [hull_polytope(rng.normal(size=(k, n)) * rng.uniform(0.5, 3.0, size=n) + rng.normal(size=n))
             for k in ([5, 7, 9, 12, 30] if n == 2 else [12, 20])]
    cases.append(rotation(n, 3) @ rc.Box(-np.arange(1, n + 1.0), np.full(n, 0.5)))
    expected = [ConvexHull(P.vertices()).volume for P in cases]
    expected[-1] = np.prod(0.5 + np.arange(1, n + 1.0))
    sizes = [P.vertices().shape[0] for P in cases]
    assert (n > 2 or min(sizes[1:]) >= 4) and (n == 2 or max(sizes) > n + 1)   # not only simplices
    monkeypatch.setattr(scipy.spatial, "ConvexHull", broken_qhull)
    monkeypatch.setattr(_volume, "ConvexHull", broken_qhull)
    for P, ref in zip(cases, expected):
        assert P.volume() == pytest.approx(ref, rel=1e-10)


def test_polytope_volume_in_one_dimension():
    """The decomposition's own 1-D case (Polytope.volume answers 1-D itself): the length."""
    from recede.sets._volume import polytope_volume

    V = np.array([[-0.5], [2.0]])
    T = np.array([[False, True], [True, False]])
    assert polytope_volume(V, np.array([[1.0], [-1.0]]), np.array([2.0, 0.5]), T) == pytest.approx(2.5, rel=1e-14)


def test_redundant_and_repeated_rows_in_the_incidence():
    """``polytope_volume`` takes redundant rows: a weakly redundant row tight on a 3-face
    (``x1 + x2 <= 2`` on the 5-cube) and a repeated facet row, with the slack-based incidence
    (``_polytope_ops.incidence``, as Polytope.volume builds it for vertices handed over without one): the
    volume is still 2^5 (each facet counted once, no pyramid over a lower face)."""
    from recede.sets import _polytope_ops as ops
    from recede.sets._volume import polytope_volume

    n = 5
    V = np.array(list(itertools.product([-1.0, 1.0], repeat=n)))
    rows = np.vstack([np.eye(n), -np.eye(n), np.r_[1.0, 1.0, 0, 0, 0] / math.sqrt(2), np.eye(n)[3]])
    offs = np.r_[np.ones(2 * n), math.sqrt(2), 1.0]
    A, b, T = ops.incidence(rows, offs, V)
    assert T[:, 2 * n].sum() == 8 and T[:, 2 * n + 1].sum() == 16   # the two extra rows are in the incidence
    assert polytope_volume(V, A, b, T) == pytest.approx(2.0 ** n, rel=1e-12)
    for extra in (2 * n, 2 * n + 1):
        keep = np.r_[np.arange(2 * n), extra]
        assert polytope_volume(V, A[keep], b[keep], T[:, keep]) == pytest.approx(2.0 ** n, rel=1e-12)


def test_each_face_volume_is_computed_once(monkeypatch):
    """The face volumes are memoised: the 6-cube's decomposition reaches some faces along several paths,
    and each distinct face (vertex subset) has its base volume taken once."""
    from recede.sets import _volume

    n = 6
    P = rotation(n, 5) @ rc.Box(-np.ones(n), np.ones(n))
    P.vertices()
    seen, bases = [], []
    face, base = _volume._face_volume, _volume._base_volume

    def counting_face(idx, *args):
        seen.append(idx.tobytes())
        return face(idx, *args)

    def counting_base(pts):
        bases.append(pts.shape)
        return base(pts)

    monkeypatch.setattr(_volume, "_face_volume", counting_face)
    monkeypatch.setattr(_volume, "_base_volume", counting_base)
    assert P.volume() == pytest.approx(2.0 ** n, rel=1e-10)
    assert len(seen) > len(set(seen))            # faces are met more than once ...
    assert len(bases) == len(set(seen))          # ... and computed once


def test_sparse_incidence_gives_the_same_volume(monkeypatch):
    """The incidence is sparse for large sets (``_enumeration._DENSE`` entries); forced sparse on small
    5- and 6-D sets, the volume is the closed form."""
    from scipy.sparse import issparse

    from recede.sets import _enumeration as en

    monkeypatch.setattr(en, "_DENSE", 0)
    for n in (5, 6):
        lo, hi = -np.arange(1, n + 1) / n, np.linspace(0.5, 2.0, n)
        P = rotation(n, 7 + n) @ rc.Box(lo, hi)
        P.vertices()
        assert issparse(P._cache["enumeration"][2])
        assert P.volume() == pytest.approx(np.prod(hi - lo), rel=1e-10)
