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
