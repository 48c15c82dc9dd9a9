"""Volume of a bounded full-dimensional polytope from its vertices and vertex-facet incidence.

Pulling decomposition: for a face F of dimension d and a vertex v0 of F,

    vol_d(F) = (1/d) * sum over the facets G of F not containing v0 of  dist(v0, aff G) * vol_{d-1}(G),

each pyramid with apex v0 over a facet G counted once. Faces are vertex subsets (the facets of F are the
inclusion-maximal sets ``F & {row i tight}``), their volumes are memoised, and the recursion stops at
dimension 3 (Qhull's ConvexHull, reliable there; a failure there recurses further), 2 (the shoelace
formula) or at a simplex (a determinant). The cost grows with the number of faces visited, not with the
size of a triangulation: Qhull's ConvexHull volume of an 8-dimensional set with 1296 vertices and 24
facets ran for minutes, while this takes about a second. Heights come from the rows themselves, so the
result is as exact as the vertices.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import issparse
from scipy.spatial import ConvexHull, QhullError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

__all__: list[str] = []

_QHULL_DIM = 3  # faces of this dimension or lower go to Qhull (2-D: shoelace)


def polytope_volume(V: FloatArray, A: FloatArray, b: FloatArray, T: Any) -> float:
    """``vol_n`` of the bounded full-dimensional ``{x : A x <= b}`` with vertices V and incidence T.

    ``A`` has unit rows; ``T[k, i]`` (dense or sparse) says that row i is tight at vertex k (redundant
    rows may be included: they never yield a maximal face).
    """
    n = V.shape[1]
    memo: dict[bytes, float] = {}
    dense = np.asarray(T.toarray() if issparse(T) else T, dtype=bool)
    return _face_volume(np.arange(V.shape[0]), np.eye(n), V, A, b, dense, memo)


def _base_volume(P: FloatArray) -> float | None:
    """Volume of the hull of P (points in R^d, full-dimensional there) in closed form or by Qhull."""
    k, d = P.shape
    if d == 1:
        return float(np.ptp(P[:, 0]))
    if k == d + 1:
        return abs(float(np.linalg.det(P[1:] - P[0]))) / math.factorial(d)
    if d == 2:
        c = P.mean(axis=0)
        order = np.argsort(np.arctan2(P[:, 1] - c[1], P[:, 0] - c[0]))
        x, y = P[order, 0], P[order, 1]
        return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    if d <= _QHULL_DIM:
        try:
            return float(ConvexHull(P).volume)
        except QhullError:
            return None
    return None


def _complement(u: FloatArray) -> FloatArray:
    """An orthonormal basis (d x (d-1)) of the complement of the unit vector u (a Householder map)."""
    d = u.shape[0]
    w = u.copy()
    w[0] -= 1.0
    nw = float(np.linalg.norm(w))
    if nw < 1e-12:
        return np.eye(d)[:, 1:]
    w /= nw
    H = np.eye(d) - 2.0 * np.outer(w, w)   # maps e_1 to u (and u to e_1)
    return H[:, 1:]


def _face_volume(idx: NDArray[np.intp], U: FloatArray, V: FloatArray, A: FloatArray, b: FloatArray,
                 T: BoolArray, memo: dict[bytes, float]) -> float:
    """``vol_d`` of the face with vertices ``V[idx]`` whose direction space has orthonormal basis U (n x d)."""
    key = idx.tobytes()  # idx is sorted (a subset of a sorted index array): one key per face
    hit = memo.get(key)
    if hit is not None:
        return hit
    d = U.shape[1]
    pts = V[idx]
    value = _base_volume((pts - pts[0]) @ U)
    if value is None:
        C = T[idx].T                                    # C[i, p]: row i tight at the face's vertex p
        counts = C.sum(axis=1)
        proper = (counts > 0) & (counts < idx.size)
        rows = np.flatnonzero(proper)
        Ci = C[rows].astype(np.int32)
        inter = Ci @ Ci.T
        size = counts[rows]
        inside = inter == size[:, None]                 # set a inside set b
        strictly = inside & (size[:, None] < size[None, :])
        same_earlier = inside & inside.T & (np.arange(rows.size)[:, None] > np.arange(rows.size)[None, :])
        facets = rows[~(strictly | same_earlier).any(axis=1)]
        apex = pts[0]
        value = 0.0
        for i in facets:
            if C[i, 0]:
                continue                                # a facet through the apex: a flat pyramid
            a = U.T @ A[i]
            na = float(np.linalg.norm(a))
            height = (b[i] - float(A[i] @ apex)) / na
            child = U @ _complement(a / na)
            value += height * _face_volume(idx[C[i]], child, V, A, b, T, memo) / d
    memo[key] = value
    return value
