"""Array-level polytope algorithms behind Polytope: LPs, redundancy, affine hulls, vertices, hulls.

Everything here works on raw ``(A, b)`` pairs for ``{x : A x <= b}``; ``b`` may hold ``+inf``
(rows that never bind). LPs go through :class:`recede.qp.LinearProgram` (HiGHS, warm-started);
vertex and facet enumeration through SciPy's Qhull.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull, QhullError

from ..errors import SolverError
from ..qp import LinearProgram, Status
from ..qp._lp import shared_program
from ._enumeration import facet_enumeration, facet_mask, tight_matrix, vertex_enumeration
from ._tolerance import GEOMETRY_TOL, offset_scale, row_norms
from ._tolerance import TOL as CHECK_TOL

FloatArray = NDArray[np.float64]
#: ``(A_unit, b_unit, tight)``: the rows of a full-dimensional set and which are tight at each vertex.
Enumerated = tuple[FloatArray, FloatArray, Any]

__all__: list[str] = []

TOL = 1e-9
#: Up to this dimension conv(V) is Qhull's ConvexHull as it comes; above, ``facet_enumeration`` (checked).
QHULL_HULL_DIM = 4


class EmptySetError(Exception):
    """Internal: the rows of a set have no common point (raised by the array-level set code)."""


def scale_of(b: FloatArray) -> float:
    finite = b[np.isfinite(b)]
    return max(1.0, float(np.max(np.abs(finite)))) if finite.size else 1.0


def finite_rows(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    keep = np.isfinite(b)
    return A[keep], b[keep]


def empty_hrep(dim: int) -> tuple[FloatArray, FloatArray]:
    """The canonical empty set ``{x : 0 x <= -1}``."""
    return np.zeros((1, dim)), np.array([-1.0])


def _check(status: Status, what: str) -> None:
    if status not in (Status.OPTIMAL, Status.INFEASIBLE, Status.UNBOUNDED):
        raise SolverError(f"HiGHS stopped with status {status.name} while computing {what}.")


def own_program(A: FloatArray, b: FloatArray) -> LinearProgram | None:
    """A LinearProgram with its own Highs object over the finite rows (None if there are none)."""
    Af, bf = finite_rows(A, b)
    return LinearProgram(Af, bf) if Af.shape[0] else None


def support(A: FloatArray, b: FloatArray, D: FloatArray, lp: LinearProgram | None = None) -> FloatArray:
    """``max d' x`` over the set for every row ``d`` of ``D``: -inf if empty, +inf if unbounded.

    ``lp`` is an optional program over the same finite rows (from ``own_program``) to reuse.
    """
    Af, bf = finite_rows(A, b)
    out = np.empty(D.shape[0])
    if Af.shape[0] == 0:
        nz = np.any(D != 0.0, axis=1)
        out[:] = np.where(nz, np.inf, 0.0)
        return out
    if lp is None:
        lp = shared_program(Af, bf)
    for i in range(D.shape[0]):
        res = lp._solve(-D[i])
        _check(res.status, "a support value")
        if res.status is Status.INFEASIBLE:
            out[:] = -np.inf
            return out
        out[i] = -res.value
    return out


def depth(A: FloatArray, b: FloatArray) -> tuple[float, float]:
    """``(t*, scale)``: ``t* = max_x min_i (b_i - a_i' x) / |a_i|`` over the finite rows (``+inf`` when
    unbounded, ``-inf`` when a zero row fails) and the data scale (``_tolerance``)."""
    Af, bf = finite_rows(A, b)
    n = A.shape[1]
    if Af.shape[0] == 0:
        return np.inf, 0.0
    norms = np.linalg.norm(Af, axis=1)
    zero = norms == 0.0
    scale = offset_scale(bf, row_norms(Af))
    if np.any(zero):
        worst_zero = float(np.min(bf[zero]))
        if Af[~zero].shape[0] == 0:
            return worst_zero, scale
        t, s = depth(Af[~zero], bf[~zero])
        return min(t, worst_zero), max(s, scale)
    lp = shared_program(np.column_stack([Af, norms]), bf)
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    res = lp._solve(cost)
    _check(res.status, "the depth of a set")
    if res.status is Status.UNBOUNDED:
        return np.inf, scale
    if res.status is not Status.OPTIMAL:  # pragma: no cover - the depth LP is always feasible
        raise SolverError(f"HiGHS stopped with status {res.status.name} on the depth LP.")
    return float(res.x[-1]), max(scale, float(np.max(np.abs(res.x[:n]), initial=0.0)))


def is_empty(A: FloatArray, b: FloatArray, tol: float = CHECK_TOL) -> bool:
    """No point within ``tol * scale`` of every row (``depth`` below ``-tol * scale``)."""
    t, scale = depth(A, b)
    return bool(t < -tol * scale)


def is_bounded(A: FloatArray, b: FloatArray) -> bool:
    """Bounded (or empty): every coordinate direction has a finite support value."""
    n = A.shape[1]
    vals = support(A, b, np.vstack([np.eye(n), -np.eye(n)]))
    return bool(np.all(vals < np.inf))


def chebyshev(A: FloatArray, b: FloatArray) -> tuple[FloatArray, float] | None:
    """Centre and radius of the largest inscribed ball; None if empty; radius inf if unbounded."""
    Af, bf = finite_rows(A, b)
    n = A.shape[1]
    if Af.shape[0] == 0:
        return np.zeros(n), np.inf
    norms = np.linalg.norm(Af, axis=1)
    lp = shared_program(np.column_stack([Af, norms]), bf,
                        bounds=(np.r_[np.full(n, -np.inf), 0.0], None))
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    res = lp._solve(cost)
    _check(res.status, "the Chebyshev centre")
    if res.status is Status.INFEASIBLE:
        return None
    if res.status is Status.UNBOUNDED:
        point = shared_program(Af, bf)._solve(np.zeros(n))
        _check(point.status, "a feasible point")
        return point.x, np.inf
    return res.x[:n], float(res.x[n])


def normalized(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray] | None:
    """Finite, nonzero, unit-norm, deduplicated rows; None when a zero row makes the set empty."""
    A, b = finite_rows(A, b)
    norms = np.linalg.norm(A, axis=1)
    zero = norms <= 1e-12 * max(1.0, float(norms.max(initial=0.0)))
    if np.any(b[zero] < -TOL):
        return None
    A, b, norms = A[~zero], b[~zero], norms[~zero]
    A = A / norms[:, None]
    b = b / norms
    if A.shape[0] > 1:
        key = np.round(A, 12)
        uniq, inverse = np.unique(key, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        best = np.full(uniq.shape[0], np.inf)
        np.minimum.at(best, inverse, b)
        first = np.full(uniq.shape[0], -1)
        for i in range(A.shape[0] - 1, -1, -1):
            first[inverse[i]] = i
        order = np.sort(first)
        A, b = A[order], best[inverse[order]]
    return A, b


def minimal(A: FloatArray, b: FloatArray, tol: float = TOL) -> tuple[FloatArray, FloatArray] | None:
    """Irredundant H-representation (unit-norm rows); None if the set is empty."""
    dim = A.shape[1]
    rows = normalized(A, b)
    if rows is None:
        return None
    A, b = rows
    if A.shape[0] == 0:
        return A.reshape(0, dim), b
    if dim == 2 and A.shape[0] > 2 and tol <= TOL:
        from ._vertex_sets import Degenerate, Polygon  # (imports this module)

        try:
            facets = Polygon(A, b).facets()  # clipping, no LP: the edges are the facets
            return A[facets], b[facets]
        except EmptySetError:
            return None
        except Degenerate:  # unbounded or lower-dimensional: the LP route below
            pass
    lp = LinearProgram(A, b)
    res = lp._solve(np.zeros(dim))
    _check(res.status, "a feasibility check")
    if res.status is Status.INFEASIBLE:
        return None
    if 2 <= dim <= 4 and A.shape[0] > dim + 1:
        fast = _facets_by_vertices(A, b, tol)
        if fast is not None:
            return A[fast], b[fast]
    keep = np.ones(A.shape[0], dtype=bool)
    one = np.zeros(1, dtype=np.int32)
    for i in range(A.shape[0]):
        one[0] = i
        bi = b[i]
        slack = max(1.0, abs(bi))
        lp.set_b_ub(np.array([bi + slack]), one)
        res = lp._solve(-A[i])
        _check(res.status, "a redundancy check")
        if res.status is Status.OPTIMAL and -res.value <= bi + tol * max(1.0, abs(bi)):
            keep[i] = False
            lp.set_b_ub(np.array([np.inf]), one)
        else:
            lp.set_b_ub(np.array([bi]), one)
    return A[keep], b[keep]


def _facets_by_vertices(A: FloatArray, b: FloatArray, tol: float) -> NDArray[np.bool_] | None:
    """Facet rows of a bounded full-dimensional set from its verified vertices; None if not applicable.

    A row is kept when it is tight at ``dim`` affinely independent vertices: it supports a facet. Rows
    tight at fewer vertices are redundant (they touch a face of lower dimension or nothing).
    """
    dim = A.shape[1]
    vals = support(A, b, np.vstack([np.eye(dim), -np.eye(dim)]))
    if not np.all(np.isfinite(vals)):
        return None
    ball = chebyshev(A, b)
    if ball is None:
        return None
    centre, radius = ball
    scale = max(1.0, float(np.max(np.abs(vals))))
    if radius <= 1e-6 * scale:
        return None
    try:
        found = vertex_enumeration(A, b, centre)
    except SolverError:
        return None
    return facet_mask(A, b, found.vertices, found.tight)


def affine_reduction(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                               FloatArray, FloatArray] | None:
    """Write a nonempty set as ``x = x0 + N z`` with ``{z : Ar z <= br}`` full-dimensional.

    Returns ``(x0, N, Ar, br, z_centre)``; None if empty. Implicit equalities are the rows whose
    minimum over the set equals their bound (one LP per row, only when the Chebyshev radius is 0).
    """
    n = A.shape[1]
    rows = normalized(A, b)
    if rows is None:
        return None
    A, b = rows
    x0 = np.zeros(n)
    N = np.eye(n)
    for _ in range(n + 1):
        ball = chebyshev(A, b)
        if ball is None:
            return None
        centre, radius = ball
        tol = TOL * scale_of(b)
        if radius > tol or N.shape[1] == 0:
            return x0, N, A, b, centre
        lows = -support(A, b, -A)
        eq = (b - lows) <= 10 * tol
        if not eq.any():
            return x0, N, A, b, centre
        E = A[eq]
        _, s, vt = np.linalg.svd(E)
        rank = int(np.sum(s > 1e-9 * max(1.0, s[0])))
        null = vt[rank:].T
        # centre satisfies E z = b_eq (to the LP tolerance); re-centre the subspace on it
        x0 = x0 + N @ centre
        shift = A @ centre
        A_new = A @ null
        b_new = b - shift
        norms = np.linalg.norm(A_new, axis=1)
        keep = norms > 1e-9
        if np.any(np.abs(b_new[~keep]) > 1e3 * tol) and np.any(b_new[~keep] < -1e3 * tol):
            return None  # pragma: no cover - numerically inconsistent equalities
        N = N @ null
        A, b = A_new[keep] / norms[keep, None], b_new[keep] / norms[keep]
        if N.shape[1] == 0:
            return x0, N, A.reshape(0, 0), b[:0], np.zeros(0)
    return x0, N, A, b, np.zeros(N.shape[1])  # pragma: no cover


def _interval(A: FloatArray, b: FloatArray) -> tuple[float, float]:
    a = A[:, 0]
    pos, neg = a > 1e-12, a < -1e-12
    hi = float(np.min(b[pos] / a[pos])) if pos.any() else np.inf
    lo = float(np.max(b[neg] / a[neg])) if neg.any() else -np.inf
    return lo, hi


def vertices(A: FloatArray, b: FloatArray) -> FloatArray:
    """Vertices of a nonempty bounded set (the caller checks both), one per row."""
    return enumerate_set(A, b)[0]


def enumerate_set(A: FloatArray, b: FloatArray) -> tuple[FloatArray, Enumerated | None]:
    """Vertices of a nonempty bounded set and, when it is full-dimensional, ``(A_unit, b_unit, tight)``.

    Lower-dimensional sets are first written in their affine hull (``affine_reduction``), so their
    vertices are exact too; the incidence is then not returned (None).
    """
    n = A.shape[1]
    red = affine_reduction(A, b)
    if red is None:
        return np.zeros((0, n)), None
    x0, N, Ar, br, centre = red
    r = N.shape[1]
    if r == 0:
        return x0[None, :], None
    if r == 1:
        lo, hi = _interval(Ar, br)
        z = np.array([[lo], [hi]]) if hi - lo > TOL * scale_of(br) else np.array([[0.5 * (lo + hi)]])
        return x0 + z @ N.T, None
    found = vertex_enumeration(Ar, br, centre)
    V = x0 + found.vertices @ N.T
    if r < n:
        return V, None
    return V, (Ar, br - Ar @ x0, found.tight)


def incidence(A: FloatArray, b: FloatArray, V: FloatArray) -> Enumerated:
    """``(A, b, tight)``: which rows of a full-dimensional set (unit rows) are tight at the vertices V."""
    size = max(float(np.max(np.abs(V), initial=0.0)), float(np.max(np.abs(b), initial=0.0)), 1e-300)
    return A, b, tight_matrix(A, b, V, GEOMETRY_TOL * size * 10)[0]


def hull_hrep(V: FloatArray) -> tuple[FloatArray, FloatArray]:
    """H-representation of conv(V) (lower-dimensional point sets give equality row pairs)."""
    k, n = V.shape
    c = V.mean(axis=0)
    Vc = V - c
    # thin SVD (a full one would build a k x k factor: 9 s for the 17 640 vertex sums of two 2-D sets);
    # zero rows make Vc at least n x n so that vt spans the whole space
    padded = Vc if k >= n else np.vstack([Vc, np.zeros((n - k, n))])
    _, s, vt = np.linalg.svd(padded, full_matrices=False)
    scale = max(1.0, float(np.max(np.abs(V))))
    r = int(np.sum(s > 1e-10 * scale)) if s.size else 0
    basis, comp = vt[:r].T, vt[r:].T
    Z = Vc @ basis
    if r == 0:
        G, g = np.zeros((0, 0)), np.zeros(0)
    elif r == 1:
        G, g = np.array([[1.0], [-1.0]]), np.array([Z[:, 0].max(), -Z[:, 0].min()])
    elif r <= QHULL_HULL_DIM:
        try:
            hull = ConvexHull(Z)
        except QhullError as exc:
            raise SolverError(f"Qhull failed on the point set: {exc}") from exc
        G, g = hull.equations[:, :-1], -hull.equations[:, -1]
        key = np.round(np.column_stack([G, g]) / scale, 10)
        _, idx = np.unique(key, axis=0, return_index=True)
        G, g = G[np.sort(idx)], g[np.sort(idx)]
    else:  # 5-D and up: Qhull's merged facets are proposals, refitted and checked (``_enumeration``)
        G, g, _ = facet_enumeration(Z)
    A_out = G @ basis.T if r else np.zeros((0, n))
    b_out = g + A_out @ c
    if comp.shape[1]:
        E = comp.T
        A_out = np.vstack([A_out, E, -E])
        b_out = np.concatenate([b_out, E @ c, -(E @ c)])
    return A_out, b_out


def fourier_motzkin(A: FloatArray, b: FloatArray, keep: list[int]) -> tuple[FloatArray, FloatArray] | None:
    """Project onto the coordinates ``keep`` by Fourier-Motzkin elimination (None if empty)."""
    n = A.shape[1]
    red = minimal(A, b)
    if red is None:
        return None
    A, b = red
    drop = [j for j in range(n) if j not in keep]
    cols = list(range(n))
    for j in drop:
        col = cols.index(j)
        a = A[:, col]
        pos, neg, zero = a > 1e-12, a < -1e-12, np.abs(a) <= 1e-12
        Ap, bp = A[pos] / a[pos, None], b[pos] / a[pos]
        An, bn = A[neg] / -a[neg, None], b[neg] / -a[neg]
        new_A = [A[zero]]
        new_b = [b[zero]]
        if Ap.shape[0] and An.shape[0]:
            new_A.append((Ap[:, None, :] + An[None, :, :]).reshape(-1, A.shape[1]))
            new_b.append((bp[:, None] + bn[None, :]).reshape(-1))
        A = np.delete(np.vstack(new_A), col, axis=1)
        b = np.concatenate(new_b)
        cols.pop(col)
        red = minimal(A, b) if A.shape[0] else (A, b)
        if red is None:
            return None
        A, b = red
    order = [cols.index(j) for j in keep]
    return A[:, order], b
