"""Bounded low-dimensional polytopes kept with their vertices while halfspaces are added.

The invariant-set iterations ask, step after step, whether new rows ``a' x <= b`` cut the current
set, and then add the rows that do. With the vertices at hand the question costs one matrix
product (``max_v a' v``) instead of one LP per row, and adding rows is exact:

Polygon     2-D. Vertices in counter-clockwise order and, for each edge, the row that defines it.
            A row is added by clipping; each new vertex is solved from its two defining rows
            (a 2x2 system), so no error accumulates over many clips. No LP at all.
QhullSet    3-D to 8-D. Verified vertices (``_enumeration.vertex_enumeration``: Qhull's halfspace
            intersection, each vertex re-solved from its rows, the set checked) about an interior point
            (the origin when it is well inside, else the Chebyshev centre by one LP, recomputed only when
            new rows come close to it), rebuilt when rows cut a vertex off.
vertex_set  the right one of the two for ``{x : A x <= b}``, or None when the fast route does not
            apply (dimension 1 or above 8, unbounded, lower-dimensional, numerically degenerate):
            callers then use LPs.

Both raise ``EmptySetError`` when a row empties the set and ``Degenerate`` when the set becomes
lower-dimensional (the callers fall back to LPs from the start, which handle that case).
``facets()`` gives the indices of the rows that support a facet: the irredundant H-representation.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix, issparse
from scipy.sparse import hstack as sparse_hstack

from ..errors import SolverError
from . import _polytope_ops as ops
from ._enumeration import facet_mask, vertex_enumeration
from ._polytope_ops import EmptySetError
from ._tolerance import GEOMETRY_TOL

FloatArray = NDArray[np.float64]

__all__: list[str] = []

#: Largest dimension for which the vertex route is used (Qhull cost and vertex counts grow fast).
MAX_VERTEX_ROUTE_DIM = 8
_BOX = 1e6  # 2-D clipping starts from the square |x|_inf <= _BOX * max(1, |b|_inf)


class Degenerate(Exception):
    """Internal: the set is (numerically) lower-dimensional or unbounded; use the LP route."""


class Polygon:
    """A bounded convex polygon: vertices counter-clockwise, edge ``i`` (from vertex ``i`` to vertex
    ``i+1``) lying on row ``labels[i]``. Rows 0..3 are the starting square.

    Polygons here have tens of vertices, so the clipping runs on Python floats: for such sizes that
    is several times faster than NumPy's per-call overhead.
    """

    __slots__ = ("_a", "_b", "_V", "_labels", "_array")

    def __init__(self, A: FloatArray, b: FloatArray) -> None:
        R = _BOX * max(1.0, float(np.max(np.abs(b), initial=0.0)))
        self._a: list[tuple[float, float]] = [(0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)]
        self._b: list[float] = [R, R, R, R]
        self._V: list[tuple[float, float]] = [(-R, -R), (R, -R), (R, R), (-R, R)]
        self._labels: list[int] = [0, 1, 2, 3]
        self._array: FloatArray | None = None
        self.add(A, b)
        if min(self._labels) < 4:
            raise Degenerate  # unbounded (or larger than the starting square)

    @property
    def vertices(self) -> FloatArray:
        if self._array is None:
            self._array = np.array(self._V, dtype=np.float64)
        return self._array

    def _meet(self, i: int, j: int, fallback: tuple[float, float]) -> tuple[float, float]:
        """The intersection point of rows i and j (``fallback`` if they are nearly parallel)."""
        (p, q), (r, t) = self._a[i], self._a[j]
        det = p * t - q * r
        if abs(det) <= 1e-13 * math.hypot(p, q) * math.hypot(r, t):
            return fallback
        b1, b2 = self._b[i], self._b[j]
        return ((b1 * t - b2 * q) / det, (p * b2 - r * b1) / det)

    def add(self, A: FloatArray, b: FloatArray) -> None:
        """Intersect with ``{x : A x <= b}`` (rows of nonzero norm), clipping row by row."""
        for (p, q), c in zip(A.tolist(), b.tolist()):
            self._clip(p, q, c)
        self._check_area()

    def _check_area(self) -> None:
        """Raise Degenerate when the polygon has (numerically) collapsed onto a segment or a point."""
        V = self._V
        if len(V) < 3:
            raise Degenerate
        area = 0.0
        for (x1, y1), (x2, y2) in zip(V, V[1:] + V[:1]):
            area += x1 * y2 - x2 * y1
        xs, ys = [v[0] for v in V], [v[1] for v in V]
        extent = max(max(xs) - min(xs), max(ys) - min(ys))
        size = max(1.0, max(map(abs, xs)), max(map(abs, ys)))
        if 0.5 * area <= 1e-12 * extent**2 or extent <= 1e-12 * size:
            raise Degenerate

    def _clip(self, p: float, q: float, c: float) -> None:
        V, L = self._V, self._labels
        self._a.append((p, q))  # every row is stored, so that labels index the rows in the order given
        self._b.append(c)
        r = len(self._b) - 1
        k = len(V)
        w = abs(p) + abs(q)
        s = [p * x + q * y - c for x, y in V]
        # a vertex is outside when it violates the row by more than rounding (relative to its size)
        out = [si > 1e-12 * (max(1.0, abs(x), abs(y)) * w + abs(c)) for si, (x, y) in zip(s, V)]
        n_out = sum(out)
        if n_out == 0:
            return
        if n_out == k:
            raise EmptySetError
        starts = [i for i in range(k) if not out[i] and out[i - 1]]          # inside after outside
        ends = [i for i in range(k) if not out[i] and out[(i + 1) % k]]      # inside before outside
        if len(starts) != 1 or len(ends) != 1:
            raise Degenerate  # not convex any more: numerically unreliable
        i0, i1 = starts[0], ends[0]
        j, m = (i1 + 1) % k, (i0 - 1) % k
        t_exit = min(max(s[i1] / (s[i1] - s[j]), 0.0), 1.0)
        t_entry = min(max(s[m] / (s[m] - s[i0]), 0.0), 1.0)
        (x1, y1), (x2, y2) = V[i1], V[j]
        exit_pt = self._meet(L[i1], r, (x1 + t_exit * (x2 - x1), y1 + t_exit * (y2 - y1)))
        (x1, y1), (x2, y2) = V[m], V[i0]
        entry_pt = self._meet(r, L[m], (x1 + t_entry * (x2 - x1), y1 + t_entry * (y2 - y1)))
        run = [(i0 + i) % k for i in range((i1 - i0) % k + 1)]
        newV = [V[i] for i in run] + [exit_pt, entry_pt]
        newL = [L[i] for i in run[:-1]] + [L[i1], r, L[m]]
        # drop zero-length edges (a new vertex on an old one): when edge i is empty, vertex i and label i
        # go together (vertex i-1 then keeps its edge, now ending at vertex i+1, the same point)
        k = len(newV)
        short = [abs(x2 - x1) + abs(y2 - y1) <= 1e-12 * max(1.0, abs(x1), abs(y1))
                 for (x1, y1), (x2, y2) in zip(newV, newV[1:] + newV[:1])]
        if any(short):
            newL = [newL[i] for i in range(k) if not short[i]]
            newV = [newV[i] for i in range(k) if not short[i]]
        if len(newV) < 3:
            raise Degenerate
        self._V, self._labels, self._array = newV, newL, None

    def facets(self) -> NDArray[np.intp]:
        """Indices (into the rows passed to ``__init__`` and ``add``, in that order) of the edges."""
        return np.unique(np.array(self._labels, dtype=np.intp)) - 4

    def rows(self) -> tuple[FloatArray, FloatArray]:
        """Every row passed so far (without the starting square)."""
        return np.array(self._a[4:], dtype=np.float64).reshape(-1, 2), np.array(self._b[4:], dtype=np.float64)


class QhullSet:
    """A bounded full-dimensional polytope in 3-D to 8-D with its verified vertices and incidence.

    The vertices come from :func:`._enumeration.vertex_enumeration` (Qhull's halfspace intersection,
    each vertex re-solved from its rows and the set checked). The interior point it needs is the origin
    when it is well inside (the usual case for invariant sets), else the Chebyshev centre (one LP),
    recomputed only when new rows come close to it. The facet rows are those tight at ``dim`` affinely
    independent vertices.
    """

    __slots__ = ("A", "b", "V", "T", "centre", "margin")

    def __init__(self, A: FloatArray, b: FloatArray) -> None:
        self.A, self.b = A, b
        self._centre(np.zeros(A.shape[1]))
        self._rebuild()

    @property
    def vertices(self) -> FloatArray:
        return self.V

    def _centre(self, guess: FloatArray | None = None) -> None:
        size = max(1.0, float(np.max(np.abs(self.b))))
        if guess is not None and float(np.min(self.b - self.A @ guess)) > 1e-3 * size:
            self.centre, self.margin = guess, 1e-3 * size
            return
        ball = ops.chebyshev(self.A, self.b)
        if ball is None:
            raise EmptySetError
        centre, radius = ball
        if not np.isfinite(radius) or radius <= 1e-7 * size:
            raise Degenerate
        self.centre, self.margin = centre, min(0.5 * radius, 1e-3 * size)

    def _rebuild(self) -> None:
        try:
            found = vertex_enumeration(self.A, self.b, self.centre)
        except SolverError as exc:  # unbounded, or numerically degenerate: the LP route decides
            raise Degenerate from exc
        self.V, self.T = found.vertices, found.tight

    def add(self, A: FloatArray, b: FloatArray) -> None:
        """Intersect with ``{x : A x <= b}`` (unit rows)."""
        if A.shape[0] == 0:
            return
        self.A, self.b = np.vstack([self.A, A]), np.concatenate([self.b, b])
        slack = b[None, :] - self.V @ A.T
        size = float(np.max(np.abs(self.V)))
        if float(slack.min()) >= -GEOMETRY_TOL * size:
            # no vertex cut off: the rows are redundant, the vertices stay (the incidence grows)
            new = slack <= GEOMETRY_TOL * size
            self.T = sparse_hstack([self.T, csr_matrix(new)], format="csr") if issparse(self.T) else \
                np.hstack([self.T, new])
            return
        if np.any(b - A @ self.centre < self.margin):  # the centre comes close to a new row: re-centre
            self._centre()
        self._rebuild()

    def facets(self) -> NDArray[np.intp]:
        """Indices of the facet-defining rows (in the order the rows were given)."""
        return np.flatnonzero(facet_mask(self.A, self.b, self.V, self.T))

    def rows(self) -> tuple[FloatArray, FloatArray]:
        return self.A, self.b


def vertex_set(A: FloatArray, b: FloatArray) -> Polygon | QhullSet | None:
    """``{x : A x <= b}`` (finite, unit-norm rows) with its vertices, or None to use LPs instead.

    Raises EmptySetError if the rows are infeasible (found by the 2-D clipping or the 3-D/4-D
    Chebyshev LP).
    """
    n = A.shape[1]
    if not 2 <= n <= MAX_VERTEX_ROUTE_DIM or A.shape[0] <= n:
        return None
    try:
        return Polygon(A, b) if n == 2 else QhullSet(A, b)
    except Degenerate:
        return None
