"""Combining polytopes: Minkowski sums and convex hulls (via vertices, or by projection)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidParameterError, SolverError
from . import _polytope_ops as ops
from ._enumeration import facet_enumeration
from ._polytope import MAX_VERTEX_DIM, Polytope, _as_set
from ._polytope_box import Box
from ._tolerance import GEOMETRY_TOL

FloatArray = NDArray[np.float64]

__all__ = ["hull"]

_DIRECT_SUMS = 5000  # from 5-D, up to this many pairwise vertex sums are hulled directly before refining


def _minkowski(P: Polytope, Q: Polytope) -> Polytope:
    dim = P.dim
    if P.is_empty() or Q.is_empty():
        return Polytope._empty(dim)
    if isinstance(P, Box) and isinstance(Q, Box):
        return Box(P.lo + Q.lo, P.hi + Q.hi)
    if dim <= MAX_VERTEX_DIM and P.is_bounded() and Q.is_bounded():
        VP, VQ = P.vertices(), Q.vertices()
        sums = (VP[:, None, :] + VQ[None, :, :]).reshape(-1, dim)
        if dim > ops.QHULL_HULL_DIM and VP.shape[0] > dim and VQ.shape[0] > dim:
            if sums.shape[0] <= _DIRECT_SUMS:  # the hull of every pairwise sum, checked, when it goes through
                try:
                    return Polytope.from_vertices(sums)
                except SolverError:
                    pass
            return _minkowski_by_refinement(VP, VQ)
        return Polytope.from_vertices(sums)
    # {x : x = y + z, A_P y <= b_P, A_Q z <= b_Q}: project (x, y) onto x
    mp = P.n_constraints
    A = np.block([[np.zeros((mp, dim)), P.A], [Q.A, -Q.A]])
    b = np.concatenate([P.b, Q.b])
    red = ops.fourier_motzkin(A, b, list(range(dim)))
    return Polytope._empty(dim) if red is None else Polytope(*red)


def _minkowski_by_refinement(VP: FloatArray, VQ: FloatArray, rounds: int = 50) -> Polytope:
    """conv(VP) + conv(VQ) from 5-D on, without the hull of all ``|VP| |VQ|`` pairwise sums.

    The sums of the two maximisers of random directions are vertices of the sum; their hull's facets are
    checked with support functions (``h_P(a) + h_Q(a) <= b``) and each violated one adds the vertex that
    maximises along it (a slightly perturbed normal, so that the maximiser is a vertex). When no facet is
    violated the hull, whose points all lie in P + Q, is P + Q.
    """
    n = VP.shape[1]
    rng = np.random.default_rng(0)
    D = rng.normal(size=(min(20_000, 50 * VP.shape[0] * VQ.shape[0]), n))
    pairs = np.unique(np.column_stack([np.argmax(D @ VP.T, axis=1), np.argmax(D @ VQ.T, axis=1)]), axis=0)
    S = VP[pairs[:, 0]] + VQ[pairs[:, 1]]
    for _ in range(rounds):
        try:
            A, b, _ = facet_enumeration(S)
        except SolverError as exc:
            raise SolverError(
                f"The Minkowski sum of two {n}-dimensional polytopes ({VP.shape[0]} and {VQ.shape[0]} vertices) "
                f"could not be written in halfspace form: its {S.shape[0]} vertices found so far are too "
                f"degenerate for a checked facet enumeration ({exc}). Its support function is exact without "
                "it (h_P + h_Q); a Box or Zonotope summand can stay a recede.sets.Zonotope.") from exc
        h = np.max(A @ VP.T, axis=1) + np.max(A @ VQ.T, axis=1)
        bad = h > b + GEOMETRY_TOL * max(1.0, float(np.max(np.abs(b))))
        if not bad.any():
            return Polytope._irredundant(A, b)
        E = A[bad] + 1e-6 * rng.normal(size=(int(bad.sum()), n))
        S = np.unique(np.vstack([S, VP[np.argmax(E @ VP.T, axis=1)] + VQ[np.argmax(E @ VQ.T, axis=1)]]), axis=0)
    raise SolverError(f"the Minkowski sum of two {n}-dimensional polytopes did not settle in {rounds} refinements.")


def hull(*sets: Any) -> Polytope:
    """The convex hull of several bounded polytopes of one dimension (via their vertices).

    Parameters
    ----------
    *sets : Polytope
        At least one set; empty sets are ignored (all empty gives the empty set).

    Raises
    ------
    InvalidParameterError
        No sets, a non-polytope, or an unbounded set.
    DimensionError
        Mixed dimensions, or ``dim > 10``.
    """
    if not sets:
        raise InvalidParameterError("hull needs at least one Polytope; got none.")
    first = sets[0]
    if not isinstance(first, Polytope):
        first = _as_set(first, "sets[0]", "hull", getattr(first, "dim", 0))
    polys = [first] + [_as_set(s, f"sets[{i + 1}]", "hull", first.dim) for i, s in enumerate(sets[1:])]
    first._require_vertex_dim("convex_hull")
    points = []
    for i, p in enumerate(polys):
        if p.is_empty():
            continue
        if not p.is_bounded():
            raise InvalidParameterError(f"sets[{i}] of hull is unbounded; hulls need bounded polytopes.")
        points.append(p.vertices())
    if not points:
        return Polytope._empty(first.dim)
    return Polytope.from_vertices(np.vstack(points))
