"""Zonotopes ``{c + G xi : ||xi||_inf <= 1}``: exact sums and linear maps, support, H-representation.

A zonotope is closed under Minkowski sums (concatenate the generators) and linear maps (map centre
and generators), which is why reachable and disturbance-invariant sets are kept in this form.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import HalfspaceIntersection

from .._frozen import view
from .._validate import as_float, as_matrix, as_vector, checked_keywords
from ..errors import DimensionError, InvalidParameterError, SolverError
from ..qp import LinearProgram, Status
from ._centred import CentredSet, fill_polygon
from ._centred import frozen_copy as _frozen
from ._polytope import Box, Polytope
from ._tolerance import check_tol

FloatArray = NDArray[np.float64]

__all__ = ["Zonotope"]

#: Largest number of generator subsets that to_polytope(), vertices() and volume() enumerate.
MAX_SUBSETS = 1_000_000
_CHUNK = 50_000
_DIRECTION_DECIMALS = 10  # rounding used to recognise parallel generators and duplicate facets


def _n_subsets(m: int, k: int, what: str) -> int:
    count = math.comb(m, k)
    if count > MAX_SUBSETS:
        raise InvalidParameterError(
            f"{what} of a Zonotope with {m} (non-parallel) generators would enumerate C({m}, {k}) = "
            f"{count} generator subsets, above the limit of {MAX_SUBSETS}. Reduce the order first "
            "(Zonotope.reduce) or work with support functions."
        )
    return count


def _subset_chunks(m: int, k: int) -> Iterator[NDArray[np.intp]]:
    """All k-subsets of range(m) as index arrays of shape (chunk, k), in chunks."""
    combos = itertools.combinations(range(m), k)
    while True:
        flat = np.fromiter(itertools.chain.from_iterable(itertools.islice(combos, _CHUNK)),
                           dtype=np.intp)
        if flat.size == 0:
            return
        yield flat.reshape(-1, k)


def _canonical_sign(V: FloatArray) -> FloatArray:
    """Flip each row of V so that its first entry that is clearly nonzero is positive."""
    lead = np.argmax(np.abs(V) > 1e-9 * np.max(np.abs(V), axis=1, keepdims=True), axis=1)
    signs = np.sign(V[np.arange(V.shape[0]), lead])
    signs[signs == 0] = 1.0
    return V * signs[:, None]


def _compact(G: FloatArray) -> FloatArray:
    """The same zonotope's generators with zero columns dropped and parallel columns merged."""
    if G.shape[1] == 0:
        return G
    norms = np.linalg.norm(G, axis=0)
    G = G[:, norms > 1e-14 * norms.max()] if norms.max() > 0 else G[:, :0]
    if G.shape[1] <= 1:
        return G
    cols = _canonical_sign(G.T)  # the sign of a generator does not change the zonotope
    units = np.round(cols / np.linalg.norm(cols, axis=1, keepdims=True), _DIRECTION_DECIMALS)
    _, label = np.unique(units, axis=0, return_inverse=True)
    label = label.reshape(-1)
    merged = np.zeros((label.max() + 1, G.shape[0]))
    np.add.at(merged, label, cols)
    return np.ascontiguousarray(merged.T)


def _basis(G: FloatArray) -> tuple[int, FloatArray | None, FloatArray | None]:
    """Rank r of G, with an orthonormal basis of its range and of the complement when r < dim."""
    dim = G.shape[0]
    if G.shape[1] == 0:
        return 0, np.zeros((dim, 0)), np.eye(dim)
    U, s, _ = np.linalg.svd(G)
    rank = int(np.sum(s > s[0] * max(G.shape) * np.finfo(float).eps * 10))
    if rank == dim:
        return rank, None, None
    return rank, U[:, :rank], U[:, rank:]


def _facet_normals(H: FloatArray) -> FloatArray:
    """Unit facet normals (one of each +/- pair) of the full-dimensional zonotope Z(0, H) in R^r.

    Each (r-1)-subset of linearly independent generators spans a facet hyperplane; its normal is
    the generalised cross product (signed (r-1)-minors). Duplicates are removed.
    """
    r, m = H.shape
    if r == 1:
        return np.ones((1, 1))
    _n_subsets(m, r - 1, "The facet enumeration")
    col_norms = np.linalg.norm(H, axis=0)
    found = []
    for idx in _subset_chunks(m, r - 1):
        sub = np.transpose(H[:, idx], (1, 0, 2))  # (K, r, r-1)
        normals = np.empty((idx.shape[0], r))
        for i in range(r):
            normals[:, i] = (-1) ** i * np.linalg.det(np.delete(sub, i, axis=1))
        size = np.linalg.norm(normals, axis=1)
        keep = size > 1e-10 * np.prod(col_norms[idx], axis=1)  # drop dependent subsets
        found.append(normals[keep] / size[keep, None])
    normals = _canonical_sign(np.vstack(found))
    _, first = np.unique(np.round(normals, _DIRECTION_DECIMALS), axis=0, return_index=True)
    return normals[np.sort(first)]


class Zonotope(CentredSet):
    """The zonotope ``{c + G xi : xi in [-1, 1]^ng}`` (centre c, generator matrix G).

    Parameters
    ----------
    center : array_like, shape (dim,)
        The centre c (finite).
    generators : array_like, shape (dim, ng), or None
        One generator per column (finite); ``ng = 0`` (or None) is the single point c. Zero and
        parallel columns are allowed and kept as given.

    Raises
    ------
    InvalidParameterError
        Non-numeric, NaN or infinite entries.
    DimensionError
        ``center`` is not a non-empty vector, or ``generators`` does not have ``dim`` rows.

    Notes
    -----
    Operators: ``Z1 + Z2`` (exact Minkowski sum), ``Z + Box`` and ``Z + v`` (translation),
    ``Z - v``, ``M @ Z`` (linear map with a matrix or a scalar), ``s * Z``, ``-Z``, ``x in Z``.
    The object is immutable; its arrays are read-only.
    """

    __slots__ = ("_center", "_generators")
    _center: FloatArray
    _generators: FloatArray
    _immutable = "Zonotope is immutable; build a new set instead."
    _fields = ("center", "generators")
    __array_ufunc__ = None  # so that ``M @ Z`` and ``v + Z`` reach the reflected methods

    @checked_keywords
    def __init__(self, center: Any, generators: Any = None) -> None:
        c = as_vector(center, "center", owner="Zonotope", broadcast=False)
        if c.shape[0] == 0:
            raise DimensionError("center of Zonotope must have at least one entry; got an empty array.")
        dim = c.shape[0]
        if generators is None:
            G = np.zeros((dim, 0))
        else:
            raw = np.asarray(generators) if isinstance(generators, (list, tuple)) else generators
            if isinstance(raw, np.ndarray) and raw.size == 0 and raw.ndim <= 2:
                raw = np.zeros((dim, 0))
            G = as_matrix(raw, "generators", owner="Zonotope", shape=(dim, None),
                          labels=("dim", "ng"))
        object.__setattr__(self, "_center", _frozen(c))
        object.__setattr__(self, "_generators", _frozen(G))

    # ----------------------------------------------------------------- construction
    @classmethod
    @checked_keywords
    def from_box(cls, box: Box) -> Zonotope:
        """The box ``{lo <= x <= hi}`` as a zonotope (centre (lo+hi)/2, diagonal generators).

        Parameters
        ----------
        box : Box
            A bounded box; zero-width axes get no generator.

        Raises
        ------
        InvalidParameterError
            ``box`` is not a Box or has an infinite bound.
        """
        if not isinstance(box, Box):
            raise InvalidParameterError(
                f"box of Zonotope.from_box must be a recede Box; got {type(box).__name__}."
            )
        if not (np.all(np.isfinite(box.lo)) and np.all(np.isfinite(box.hi))):
            raise InvalidParameterError(
                f"box of Zonotope.from_box must be bounded; got {box!r}. A zonotope has finite extent."
            )
        radius = 0.5 * (box.hi - box.lo)
        G = np.diag(radius)[:, radius > 0]
        return cls(0.5 * (box.lo + box.hi), G)

    # ----------------------------------------------------------------- attributes
    generators: FloatArray = view("_generators", "The generator matrix G, shape (dim, ng), one generator per column.")

    @property
    def n_generators(self) -> int:
        """Number of generators ng (columns of G, as stored)."""
        return int(self._generators.shape[1])

    @property
    def order(self) -> float:
        """The order ng / dim."""
        return self.n_generators / self.dim

    def __repr__(self) -> str:
        return f"Zonotope(dim={self.dim}, generators={self.n_generators})"

    # ----------------------------------------------------------------- algebra (see CentredSet)
    def _add_set(self, other: Any) -> Any:
        if isinstance(other, Zonotope):
            if other.dim != self.dim:
                raise DimensionError(
                    f"Cannot add a Zonotope of dimension {other.dim} to one of dimension {self.dim}."
                )
            return Zonotope(self._center + other._center,
                            np.hstack([self._generators, other._generators]))
        if isinstance(other, Box):
            if other.dim != self.dim:
                raise DimensionError(
                    f"Cannot add a Box of dimension {other.dim} to a Zonotope of dimension {self.dim}."
                )
            return self + Zonotope.from_box(other)
        return NotImplemented

    def _scaled(self, s: float) -> FloatArray:
        return s * self._generators

    def _mapped(self, M: FloatArray) -> FloatArray:
        return M @ self._generators

    def _spread(self, d: FloatArray) -> Any:  # sum_j |g_j' d|
        return np.abs(d @ self._generators).sum(axis=-1)

    # ----------------------------------------------------------------- queries
    def interval_hull(self) -> Box:
        """The smallest box containing Z: ``c -/+ sum_j |g_j|``."""
        radius = np.abs(self._generators).sum(axis=1)
        return Box(self._center - radius, self._center + radius)

    def _within(self, X: FloatArray, tol: Any) -> NDArray[np.bool_]:
        """For each row x of X: min over xi in [-1, 1]^ng of ||c + G xi - x||_inf <= tol (per point).

        One HiGHS LP in (xi, s) shared by all points (only the right-hand side changes, so each
        solve warm-starts); points outside the interval hull are rejected without an LP.
        """
        G = self._generators
        dim, ng = G.shape
        R = X - self._center
        tol = np.broadcast_to(np.asarray(tol, dtype=np.float64), (X.shape[0],))
        out = np.max(np.abs(R) - np.abs(G).sum(axis=1), axis=1) <= tol
        if ng == 0:
            return out & (np.max(np.abs(R), axis=1) <= tol)
        todo = np.flatnonzero(out)
        if todo.size == 0:
            return out
        ones = np.ones((dim, 1))
        lo = np.r_[-np.ones(ng), 0.0]
        hi = np.r_[np.ones(ng), np.inf]
        program = LinearProgram(np.block([[G, -ones], [-G, -ones]]),
                                np.concatenate([R[todo[0]], -R[todo[0]]]), bounds=(lo, hi))
        cost = np.zeros(ng + 1)
        cost[-1] = 1.0
        for i in todo:
            program.set_b_ub(np.concatenate([R[i], -R[i]]))
            result = program.solve(cost)
            if result.status is not Status.OPTIMAL:
                raise SolverError(
                    f"Zonotope.contains: the membership LP ended with status {result.status.name}."
                )
            xi = np.clip(result.x[:ng], -1.0, 1.0)  # residual recomputed from a feasible xi
            out[i] = bool(np.max(np.abs(G @ xi - R[i])) <= tol[i])
        return out

    @checked_keywords
    def contains(self, x: Any, tol: float | None = None) -> bool | NDArray[np.bool_]:
        """True if ``x`` lies in Z to the tolerance of ``recede.sets`` (one HiGHS LP per point).

        A point passes when its inf-norm distance from Z is at most ``tol * scale``, with ``scale`` the
        larger of Z's size (the largest ``|c_j| + sum_i |G_ji|``) and ``|x|_inf``.

        Parameters
        ----------
        x : array_like, shape (dim,) or (k, dim)
            One point, or k points as rows (then a boolean array of shape (k,) is returned).
        tol : float, optional
            Relative tolerance, default ``1e-7`` (0: exact).
        """
        tol_ = check_tol(tol, "Zonotope.contains")
        size = float(np.max(np.abs(self._center) + np.abs(self._generators).sum(axis=1), initial=0.0))
        if np.ndim(x) == 2:
            pts = as_matrix(x, "x", owner="Zonotope.contains", shape=(None, self.dim),
                            labels=("k", "dim"))
            scale = np.maximum(size, np.max(np.abs(pts), axis=1, initial=0.0))
            return self._within(pts, tol_ * scale)
        point = as_vector(x, "x", owner="Zonotope.contains", size=self.dim, label="dim",
                          broadcast=False)
        scale_1 = max(size, float(np.max(np.abs(point), initial=0.0)))
        return bool(self._within(point[None, :], np.array([tol_ * scale_1]))[0])

    def __contains__(self, x: Any) -> bool:
        return bool(self.contains(x))

    # ----------------------------------------------------------------- conversions
    def to_polytope(self) -> Polytope:
        """The exact H-representation ``Polytope(A, b)`` (irredundant up to rounding).

        Zero generators are dropped and parallel ones merged; each (r-1)-subset of independent
        generators gives a pair of facets ``+/- a`` with ``b = +/- a'c + sum_j |a' g_j|``
        (unit normals a, duplicates removed), where r is the rank of G. A lower-dimensional
        zonotope (r < dim) gets these facets inside its affine hull plus equality pairs for the
        hull; a point gets ``x <= c, -x <= -c``.

        Cost: C(m, r-1) subsets of the m non-parallel generators, r determinants each; raises
        InvalidParameterError above ``MAX_SUBSETS`` subsets (reduce the order first). The
        result has at most ``2 C(m, r-1)`` rows (plus ``2 (dim - r)``).
        """
        G = _compact(self._generators)
        c = self._center
        rank, B, N = _basis(G)
        rows = []
        if rank > 0:
            H = G if B is None else B.T @ G
            normals = _facet_normals(H)
            rows.append(normals if B is None else normals @ B.T)
        if N is not None and N.shape[1] > 0:
            rows.append(N.T)
        A = np.vstack(rows)
        offset = A @ c
        width = np.abs(A @ G).sum(axis=1)
        if N is not None and N.shape[1] > 0:
            width[A.shape[0] - N.shape[1]:] = 0.0
        return Polytope(np.vstack([A, -A]), np.concatenate([offset + width, width - offset]))

    def vertices(self) -> FloatArray:
        """The extreme points, shape (nv, dim); each is exactly ``c + G s`` for a sign vector s.

        1-D and rank-1: the two end points. Rank 2 (including planar zonotopes in higher
        dimension): the polygon by sorting generator angles, counter-clockwise for dim 2, in
        O(ng log ng). Rank r >= 3: Qhull's halfspace intersection of the H-representation, each
        vertex then snapped to its exact sign vector; the count grows like ng^(r-1), so this is
        meant for low dimension (r <= ~6). A point zonotope returns its centre.
        """
        G = _compact(self._generators)
        c = self._center
        rank, B, _ = _basis(G)
        m = G.shape[1]
        if rank == 0:
            return _frozen(c[None, :])
        H = G if B is None else B.T @ G
        if rank == 1:
            S = np.vstack([-np.ones(m), np.ones(m)])
        elif rank == 2:
            upper = (H[1] > 0) | ((H[1] == 0) & (H[0] > 0))
            flip = np.where(upper, 1.0, -1.0)
            G, H = G * flip, H * flip
            order = np.argsort(np.arctan2(H[1], H[0]), kind="stable")
            S = -np.ones((2 * m, m))
            for step, j in enumerate(order):
                S[step + 1:step + 1 + m, j] = 1.0
        else:
            normals = _facet_normals(H)
            offsets = np.abs(normals @ H).sum(axis=1)
            halfspaces = np.vstack([np.hstack([normals, -offsets[:, None]]),
                                    np.hstack([-normals, -offsets[:, None]])])
            hsi = HalfspaceIntersection(halfspaces, np.zeros(rank))
            all_normals = np.vstack([normals, -normals])
            signs = []
            for active in hsi.dual_facets:
                direction = all_normals[np.asarray(active)].sum(axis=0)
                signs.append(np.where(direction @ H >= 0, 1.0, -1.0))
            S = np.unique(np.array(signs), axis=0)
        V = c + S @ G.T
        if rank == 2 and self.dim == 2:
            return _frozen(V)
        return _frozen(V[np.lexsort(V.T[::-1])])

    def volume(self) -> float:
        """The dim-dimensional volume ``2^dim sum_S |det G_S|`` over all dim-subsets S of generators.

        Exact (up to rounding); 0 for a lower-dimensional zonotope. In 2-D this is
        ``4 sum_{i<j} |det [g_i g_j]|``. Cost: C(m, dim) determinants over the m non-parallel
        generators; raises InvalidParameterError above ``MAX_SUBSETS``.
        """
        G = _compact(self._generators)
        n, m = G.shape
        if m < n or _basis(G)[0] < n:
            return 0.0
        _n_subsets(m, n, "The volume")
        total = 0.0
        for idx in _subset_chunks(m, n):
            total += float(np.abs(np.linalg.det(np.transpose(G[:, idx], (1, 0, 2)))).sum())
        return float(2.0 ** n * total)

    @checked_keywords
    def reduce(self, order: float) -> Zonotope:
        """An outer approximation with at most ``floor(order * dim)`` generators (Girard's method).

        Generators are ranked by ``||g||_1 - ||g||_inf``; the lowest-ranked are replaced by their
        interval hull (dim axis-aligned generators) and the ``floor(order * dim) - dim`` others are
        kept. The result contains Z and lies in Z's interval hull; ``order = 1`` gives the interval
        hull itself. If Z already has few enough generators it is returned unchanged.

        Parameters
        ----------
        order : float
            Target order, at least 1.
        """
        target = as_float(order, "order", owner="Zonotope.reduce", minimum=1.0)
        G = self._generators
        n = self.dim
        limit = int(math.floor(target * n + 1e-12))
        if G.shape[1] <= limit:
            return self
        n_keep = limit - n
        score = np.abs(G).sum(axis=0) - np.abs(G).max(axis=0)
        ranked = np.argsort(score, kind="stable")
        boxed, kept = ranked[: G.shape[1] - n_keep], ranked[G.shape[1] - n_keep:]
        radius = np.abs(G[:, boxed]).sum(axis=1)
        box_generators = np.diag(radius)[:, radius > 0]
        return Zonotope(self._center, np.hstack([G[:, np.sort(kept)], box_generators]))

    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Draw a 2-D zonotope as a filled polygon (from ``vertices()``) and return the axes.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on; a new Figure with one Axes is created if omitted.
        **style
            Passed to ``matplotlib.patches.Polygon`` (default ``alpha=0.4``).

        Raises
        ------
        DimensionError
            The zonotope is not 2-D.
        """
        if self.dim != 2:
            raise DimensionError(f"Zonotope.plot draws 2-D zonotopes; this one has dim={self.dim}.")
        return fill_polygon(ax, self.vertices(), style)
