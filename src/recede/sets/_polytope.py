"""Polytopes in halfspace form ``{x : A x <= b}``: set algebra, LPs, vertices, volume, plots.

The H-representation is canonical (rows may be redundant until :meth:`Polytope.minimal`). LPs go
through HiGHS (:class:`recede.qp.LinearProgram`), vertex and facet enumeration through Qhull; the
array-level algorithms live in ``_polytope_ops``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, view
from .._validate import as_float, as_matrix, as_vector
from ..errors import DimensionError, InfeasibleError, InvalidParameterError
from . import _polytope_ops as ops
from ._tolerance import TOL, check_tol, passes, point_margins, value_margins

FloatArray = NDArray[np.float64]

__all__ = ["Polytope", "Box", "hull"]

#: Above this dimension vertex enumeration (vertices, volume, sums, hulls, plots) is refused.
MAX_VERTEX_DIM = 10


def _frozen(arr: FloatArray) -> FloatArray:
    arr = np.array(arr, dtype=np.float64)
    arr.flags.writeable = False
    return arr


def _as_set(value: Any, name: str, owner: str, dim: int) -> Polytope:
    """A Polytope from a Polytope or anything with ``to_polytope()`` (Zonotope, ...)."""
    if not isinstance(value, Polytope) and hasattr(value, "to_polytope"):
        value = value.to_polytope()
    if not isinstance(value, Polytope):
        raise InvalidParameterError(f"{name} of {owner} must be a Polytope; got {type(value).__name__}.")
    if value.dim != dim:
        raise DimensionError(f"{name} of {owner} has dimension {value.dim} but the polytope has dim={dim}.")
    return value


class Polytope(Frozen):
    """The polyhedron ``{x : A x <= b}`` (bounded or not), stored in halfspace form.

    Parameters
    ----------
    A : array_like, shape (m, dim)
        Constraint normals, one row per halfspace (finite; zero rows are allowed: ``0 <= b_i``
        holds or makes the set empty).
    b : array_like, shape (m,)
        Offsets; entries may be ``+inf`` (a row that never binds); NaN is rejected
        (InvalidParameterError naming ``b``), ``-inf`` too (DimensionError).

    Notes
    -----
    Operators: ``P + Q`` Minkowski sum (``P + t`` translation), ``P - Q`` Pontryagin difference
    (``P - t`` translation), ``M @ P`` linear map (a scalar too), ``P & Q`` intersection,
    ``x in P``, ``P <= Q`` / ``P >= Q`` inclusion. Empty results are represented by the
    canonical empty polytope ``{x : 0 x <= -1}``. Vertex-based operations (vertices, volume,
    bounded Minkowski sums, hulls, non-invertible maps, vertex projection, plots) use Qhull's
    proposals, re-solved and checked (``recede.sets._enumeration``), and are limited to
    ``dim <= 10``; they are exercised up to 8-D. Membership, inclusion and emptiness use the
    relative tolerance policy of ``recede.sets._tolerance`` (default ``1e-7`` of the data's size).
    """

    __slots__ = ("_A", "_b", "_cache")
    _A: FloatArray
    _b: FloatArray
    _cache: dict[str, Any]
    _immutable = "{cls} is immutable; build a new set instead."
    _fields = ("A", "b")  # pickled and copied as its data (the LP/vertex cache is dropped)
    _shared_copies = True
    __array_ufunc__ = None  # so that ``M @ P`` reaches ``P.__rmatmul__``

    def __init__(self, A: Any, b: Any) -> None:
        A_ = as_matrix(A, "A", owner="Polytope")
        b_ = as_vector(b, "b", owner="Polytope", size=A_.shape[0], label="rows of A", allow_inf=True,
                       broadcast=False)
        if (b_ == -np.inf).any():
            raise DimensionError("b of Polytope must not contain -inf (the set would be empty).")
        object.__setattr__(self, "_A", _frozen(A_))
        object.__setattr__(self, "_b", _frozen(b_))
        object.__setattr__(self, "_cache", {})

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_vertices(cls, V: Any) -> Polytope:
        """The convex hull of the points ``V`` (one per row), in halfspace form.

        Parameters
        ----------
        V : array_like, shape (k, dim)
            Points (finite, ``k >= 1``); a 1-D array is read as ``k`` points in 1-D.

        Returns
        -------
        Polytope
            Qhull facets of the hull. A lower-dimensional point set (for example collinear
            points in 2-D) gives the exact lower-dimensional polytope: its affine hull is
            written as pairs of opposite inequalities. A single point gives ``{v}``.

        Raises
        ------
        InvalidParameterError
            No points, or NaN/inf entries (the message names ``V``).
        """
        arr = np.asarray(V, dtype=np.float64) if not isinstance(V, (str, bytes)) else V
        if isinstance(arr, np.ndarray) and arr.ndim == 1:
            arr = arr.reshape(-1, 1)
        pts = as_matrix(arr, "V", owner="Polytope.from_vertices")
        if pts.shape[0] == 0 or pts.shape[1] == 0:
            raise InvalidParameterError(
                f"V of Polytope.from_vertices must hold at least one point of dimension >= 1; got shape {pts.shape}.")
        if pts.shape[1] > MAX_VERTEX_DIM:
            raise DimensionError(
                f"V of Polytope.from_vertices has dimension {pts.shape[1]}; hulls are limited to "
                f"dim <= {MAX_VERTEX_DIM}.")
        A, b = ops.hull_hrep(pts)
        return cls(A, b)

    @classmethod
    def _empty(cls, dim: int) -> Polytope:
        return Polytope(*ops.empty_hrep(dim))

    @classmethod
    def _irredundant(cls, A: FloatArray, b: FloatArray, vertices: FloatArray | None = None,
                     tight: Any = None) -> Polytope:
        """A Polytope whose rows the caller knows to be irredundant, finite and of unit norm.

        It is its own ``minimal()`` (at the default tolerance); with ``vertices`` (the caller
        computed them exactly) it is also known to be nonempty and bounded, and ``tight`` (vertices x
        rows, boolean) is their incidence with the rows.
        """
        P = cls(A, b)
        P._cache[f"minimal{1e-9}"] = P
        if vertices is not None:
            P._cache.update(vertices=_frozen(vertices), empty=False, bounded=True, ready=True)
            if tight is not None:
                P._cache["enumeration"] = (P._A, P._b, tight)
        return P

    # ------------------------------------------------------------------ attributes
    A: FloatArray = view("_A", "Halfspace normals, shape (m, dim).")
    b: FloatArray = view("_b", "Halfspace offsets, shape (m,).")

    @property
    def dim(self) -> int:
        """Dimension of the ambient space."""
        return int(self._A.shape[1])

    @property
    def n_constraints(self) -> int:
        """Number of halfspace rows (redundant ones included)."""
        return int(self._A.shape[0])

    # ------------------------------------------------------------------ membership, LPs
    def contains(self, x: Any, tol: float | None = None) -> Any:
        """Whether points lie in the set, to the tolerance of ``recede.sets`` (relative to the data).

        Point x passes when every row's unit margin ``(b_i - a_i' x) / |a_i|`` is at least
        ``-tol * scale``, with ``scale = max(max_i |b_i| / |a_i|, |x|_inf)`` (module ``_tolerance``).

        Parameters
        ----------
        x : array_like, shape (dim,) or (k, dim)
            One point, or ``k`` points as rows.
        tol : float, optional
            Relative tolerance, default ``1e-7``; 0 compares exactly; a negative value asks for a margin
            of ``|tol| * scale`` inside every row.

        Returns
        -------
        bool or ndarray of bool, shape (k,)
        """
        owner = f"{type(self).__name__}.contains"
        tol_ = check_tol(tol, owner, signed=True)
        arr = np.asarray(x) if not isinstance(x, (str, bytes)) else x
        if isinstance(arr, np.ndarray) and arr.ndim == 2 and arr.shape[1] == self.dim and not (
                arr.shape[0] == self.dim and arr.shape[1] == 1 and self.dim > 1):
            pts = as_matrix(arr, "x", owner=owner, shape=(None, self.dim), labels=("k", "dim"))
            margins, scale = point_margins(self._A, self._b, pts)
            return np.asarray(passes(margins, scale, tol_), dtype=bool).reshape(pts.shape[0])
        point = as_vector(x, "x", owner=owner, size=self.dim, label="dim")
        margins, scale = point_margins(self._A, self._b, point[None, :])
        return bool(np.all(margins[0] >= -tol_ * float(scale[0])))

    def __contains__(self, x: Any) -> bool:
        return bool(self.contains(x))

    def _directions(self, d: Any, owner: str) -> tuple[FloatArray, bool]:
        arr = np.asarray(d) if not isinstance(d, (str, bytes)) else d
        if isinstance(arr, np.ndarray) and arr.ndim == 2:
            return as_matrix(arr, "d", owner=owner, shape=(None, self.dim), labels=("k", "dim")), True
        return as_vector(d, "d", owner=owner, size=self.dim, label="dim")[None, :], False

    def support(self, d: Any) -> Any:
        """The support function ``h(d) = max {d' x : x in P}``.

        Parameters
        ----------
        d : array_like, shape (dim,) or (k, dim)
            One direction or ``k`` directions as rows (finite).

        Returns
        -------
        float or ndarray, shape (k,)
            ``+inf`` where the set is unbounded in ``d``; ``-inf`` everywhere if it is empty.
        """
        D, many = self._directions(d, f"{type(self).__name__}.support")
        vals = self._support(D)
        return vals if many else float(vals[0])

    def _support(self, D: FloatArray) -> FloatArray:
        verts = self._cache.get("vertices")
        if verts is None and D.shape[0] >= 12 and self.dim <= 3 and self.n_constraints <= 200:
            if self._vertex_ready():
                verts = self.vertices()
        if verts is not None:
            if verts.shape[0] == 0:
                return np.full(D.shape[0], -np.inf)
            return np.max(D @ verts.T, axis=1)
        calls = self._cache.get("support_calls", 0) + 1
        self._cache["support_calls"] = calls
        if calls >= 3:  # queried repeatedly: keep a warm-started LP of its own
            if "lp" not in self._cache:
                self._cache["lp"] = ops.own_program(self._A, self._b)
            return ops.support(self._A, self._b, D, self._cache["lp"])
        return ops.support(self._A, self._b, D)

    def _vertex_ready(self) -> bool:
        if "ready" not in self._cache:
            self._cache["ready"] = (not self.is_empty()) and self.is_bounded()
        return bool(self._cache["ready"])

    def is_empty(self) -> bool:
        """True if no point satisfies all rows to the tolerance of ``recede.sets`` (one LP).

        The LP finds the depth ``t* = max_x min_i (b_i - a_i' x) / |a_i|`` (negative: the least uniform
        violation); the set is empty when ``t* < -1e-7 * scale``, ``scale`` the largest of
        ``|b_i| / |a_i|`` and the LP point's coordinates. Lower-dimensional sets are not empty.
        """
        if "empty" not in self._cache:
            self._cache["empty"] = ops.is_empty(self._A, self._b)
        return bool(self._cache["empty"])

    def is_bounded(self) -> bool:
        """True if the set is bounded (empty sets are): ``2 dim`` support LPs."""
        if "bounded" not in self._cache:
            self._cache["bounded"] = ops.is_bounded(self._A, self._b)
        return bool(self._cache["bounded"])

    def chebyshev_center(self) -> tuple[FloatArray, float]:
        """Centre and radius of the largest Euclidean ball inside the set (one LP).

        Returns
        -------
        center : ndarray, shape (dim,)
        radius : float
            0 for a lower-dimensional set; ``inf`` for a set holding arbitrarily large balls
            (then ``center`` is some point of the set).

        Raises
        ------
        InfeasibleError
            If the set is empty.
        """
        ball = ops.chebyshev(self._A, self._b)
        if ball is None:
            raise InfeasibleError(f"{self!r} is empty: it has no Chebyshev centre.")
        return np.array(ball[0]), float(max(ball[1], 0.0))

    def minimal(self, tol: float = 1e-9) -> Polytope:
        """The same set without redundant rows (one warm-started LP per row).

        Zero rows, ``+inf`` rows and duplicates are removed first; remaining rows are scaled to
        unit norm. An empty set gives the canonical empty polytope ``{x : 0 x <= -1}``.

        Parameters
        ----------
        tol : float, default 1e-9
            A row is redundant if the others bound ``a_i' x`` by ``b_i + tol max(1, |b_i|)``.
        """
        tol_ = as_float(tol, "tol", owner="Polytope.minimal", minimum=0.0)
        key = f"minimal{tol_}"
        if key not in self._cache:
            red = ops.minimal(self._A, self._b, tol_)
            self._cache[key] = Polytope._empty(self.dim) if red is None else Polytope(*red)
            if red is None:
                self._cache["empty"] = True
        result: Polytope = self._cache[key]
        return result

    # ------------------------------------------------------------------ vertices, volume
    def _require_vertex_dim(self, what: str) -> None:
        if self.dim > MAX_VERTEX_DIM:
            raise DimensionError(
                f"{type(self).__name__}.{what} enumerates vertices, limited to dim <= {MAX_VERTEX_DIM}; "
                f"this set has dim={self.dim}.")

    def vertices(self) -> FloatArray:
        """The vertices, one per row.

        Qhull's halfspace intersection about the Chebyshev centre proposes them; each is then solved
        again from its own rows and the whole set is checked (feasibility, rank, every edge of every
        simple vertex leads to a vertex found), with Qhull's joggle and an exhaustive search as
        fallbacks (``recede.sets._enumeration``). Lower-dimensional sets are first reduced to their
        affine hull (implicit equalities found by LPs), so their vertices are exact too. An empty set
        gives shape ``(0, dim)``.

        Raises
        ------
        InvalidParameterError
            If the set is unbounded.
        DimensionError
            If ``dim > 10``.
        SolverError
            If no enumeration route passes the checks (a numerically degenerate set).
        """
        cached = self._cache.get("vertices")
        if cached is None:
            self._require_vertex_dim("vertices")
            if self.is_empty():
                cached = np.zeros((0, self.dim))
            elif not self.is_bounded():
                raise InvalidParameterError(
                    f"{self!r} is unbounded: it has no vertex representation; intersect it with a Box first.")
            else:
                cached, found = ops.enumerate_set(self._A, self._b)
                if found is not None:
                    self._cache["enumeration"] = found
            cached = _frozen(cached)
            self._cache["vertices"] = cached
        verts: FloatArray = cached
        return verts

    def volume(self) -> float:
        """The ``dim``-dimensional volume, from the verified vertices (``dim <= 10``).

        Up to 4-D, Qhull's ConvexHull volume of the vertices; from 5-D, or when Qhull fails, an exact
        pulling decomposition over the faces (``recede.sets._volume``). 0 for empty and
        lower-dimensional sets; ``inf`` for unbounded nonempty sets with an interior; in 1-D the length.
        """
        if self.is_empty():
            return 0.0
        if not self.is_bounded():
            return np.inf if self.chebyshev_center()[1] > 0 else 0.0
        verts = self.vertices()
        if self.dim == 1:
            return float(np.ptp(verts[:, 0])) if verts.shape[0] else 0.0
        found = self._cache.get("enumeration")
        if found is None:  # lower-dimensional, or vertices handed over without their incidence
            red = ops.affine_reduction(self._A, self._b)
            if red is None or red[1].shape[1] < self.dim or verts.shape[0] <= self.dim:
                return 0.0
            found = ops.incidence(red[2], red[3], verts)
            self._cache["enumeration"] = found
        from ._volume import polytope_volume

        if self.dim <= 4:
            from scipy.spatial import ConvexHull, QhullError

            try:
                return float(ConvexHull(verts).volume)
            except QhullError:
                pass
        return polytope_volume(verts, *found)

    # ------------------------------------------------------------------ set algebra
    def __and__(self, other: Any) -> Polytope:
        if not isinstance(other, Polytope) and not hasattr(other, "to_polytope"):
            return NotImplemented
        Q = _as_set(other, "other", "Polytope.__and__", self.dim)
        return Polytope(np.vstack([self._A, Q._A]), np.concatenate([self._b, Q._b]))

    def intersect(self, other: Any) -> Polytope:
        """The intersection ``P & Q`` (rows stacked, not reduced).

        Parameters
        ----------
        other : Polytope
            Same dimension.
        """
        return self & _as_set(other, "other", "Polytope.intersect", self.dim)

    def _translate(self, t: FloatArray) -> Polytope:
        return Polytope(self._A, self._b + self._A @ t)

    def _vector(self, value: Any, owner: str) -> FloatArray | None:
        if isinstance(value, (Polytope, str, bytes)) or hasattr(value, "support"):
            return None
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            return None
        if arr.ndim == 0 and self.dim != 1:
            return None
        return as_vector(value, "t", owner=owner, size=self.dim, label="dim")

    def __add__(self, other: Any) -> Polytope:
        t = self._vector(other, "Polytope.__add__")
        if t is not None:
            return self._translate(t)
        if not isinstance(other, Polytope) and not hasattr(other, "to_polytope"):
            return NotImplemented
        Q = _as_set(other, "other", "Polytope.__add__", self.dim)
        return _minkowski(self, Q)

    def __radd__(self, other: Any) -> Polytope:
        t = self._vector(other, "Polytope.__radd__")
        if t is None:
            return NotImplemented
        return self._translate(t)

    def __sub__(self, other: Any) -> Polytope:
        t = self._vector(other, "Polytope.__sub__")
        if t is not None:
            return self._translate(-t)
        if not hasattr(other, "support"):
            return NotImplemented
        return self.pontryagin_difference(other)

    def pontryagin_difference(self, other: Any, through: Any = None) -> Polytope:
        """``P - M Q = {x : x + M q in P for every q in Q}``: each row tightened by ``h_Q(M' a_i)``.

        Parameters
        ----------
        other : Polytope or any set with ``support(D)`` for a (k, dim) array (Zonotope, ...)
            The subtracted set Q. Exact for any H-representation of ``P``. An empty result is the
            canonical empty polytope; an empty ``Q`` gives the whole space.
        through : array_like, shape (dim, other.dim), optional
            The map M from Q's space into P's (the identity when omitted): ``U - K E`` is
            ``U.pontryagin_difference(E, through=K)``, without forming the image ``K E``.
        """
        owner = "Polytope.pontryagin_difference"
        M = None if through is None else as_matrix(through, "through", owner=owner)
        expected = self.dim if M is None else M.shape[1]
        if M is not None and M.shape[0] != self.dim:
            raise DimensionError(f"through of {owner} must have dim={self.dim} rows; got shape {M.shape}.")
        if getattr(other, "dim", expected) != expected:
            raise DimensionError(
                f"other of {owner} has dimension {other.dim} but "
                + (f"the polytope has dim={self.dim}." if M is None else f"through has {expected} columns."))
        keep = np.isfinite(self._b)
        A, b = self._A[keep], self._b[keep]
        if A.shape[0] == 0:
            return Polytope(self._A, self._b)
        new_b = ops.tightened_offsets(A, b, other, M)
        if np.any(new_b == np.inf):  # Q empty (a support value -inf): every x qualifies
            return Polytope(np.zeros((0, self.dim)), np.zeros(0))
        if np.any(new_b == -np.inf):
            return Polytope._empty(self.dim)
        return Polytope(A, new_b)

    def __rmatmul__(self, M: Any) -> Polytope:
        return self.linear_map(M)

    def __mul__(self, s: Any) -> Polytope:
        if isinstance(s, (int, float, np.integer, np.floating)) and not isinstance(s, bool):
            return self.linear_map(float(s))
        return NotImplemented

    __rmul__ = __mul__

    def __neg__(self) -> Polytope:
        return self.linear_map(-1.0)

    def linear_map(self, M: Any) -> Polytope:
        """The image ``M P = {M x : x in P}``.

        Parameters
        ----------
        M : float or array_like, shape (k, dim)
            A scalar (scales the set), an invertible square matrix (exact H-form
            ``A M^{-1}``), or any other matrix (via the vertices of a bounded ``P``, or
            Fourier-Motzkin projection of ``{(y, x) : y = M x, A x <= b}`` if unbounded).
        """
        owner = "Polytope.linear_map"
        if np.ndim(M) == 0:
            s = as_float(M, "M", owner=owner)
            if s == 0.0:
                if self.is_empty():
                    return Polytope._empty(self.dim)
                return Box(np.zeros(self.dim), np.zeros(self.dim))
            return Polytope(self._A * np.sign(s), self._b * abs(s))
        Mat = as_matrix(M, "M", owner=owner, shape=(None, self.dim), labels=("k", "dim"))
        k = Mat.shape[0]
        if k == self.dim:
            cond = np.linalg.cond(Mat)
            if np.isfinite(cond) and cond < 1e10:
                return Polytope(np.linalg.solve(Mat.T, self._A.T).T, self._b)
        if self.is_empty():
            return Polytope._empty(k)
        if self.is_bounded() and self.dim <= MAX_VERTEX_DIM and k <= MAX_VERTEX_DIM:
            return Polytope.from_vertices(self.vertices() @ Mat.T)
        lifted_A = np.block([[np.eye(k), -Mat], [-np.eye(k), Mat], [np.zeros((self.n_constraints, k)), self._A]])
        lifted_b = np.concatenate([np.zeros(2 * k), self._b])
        red = ops.fourier_motzkin(lifted_A, lifted_b, list(range(k)))
        return Polytope._empty(k) if red is None else Polytope(*red)

    def affine_map(self, M: Any, t: Any = None) -> Polytope:
        """The image ``{M x + t : x in P}``.

        Parameters
        ----------
        M : float or array_like, shape (k, dim)
            Linear part (see :meth:`linear_map`).
        t : array_like, shape (k,), optional
            Offset (none: the linear map alone).
        """
        image = self.linear_map(M)
        if t is None:
            return image
        return image + as_vector(t, "t", owner="Polytope.affine_map", size=image.dim, label="k")

    def preimage(self, M: Any) -> Polytope:
        """The preimage ``{x : M x in P}`` (exact: rows ``A M``).

        Parameters
        ----------
        M : float or array_like, shape (dim, n)
            A scalar or a matrix with ``dim`` rows; the result lives in ``R^n``.
        """
        if np.ndim(M) == 0:
            s = as_float(M, "M", owner="Polytope.preimage")
            return Polytope(self._A * s, self._b)
        Mat = as_matrix(M, "M", owner="Polytope.preimage", shape=(self.dim, None), labels=("dim", "n"))
        return Polytope(self._A @ Mat, self._b)

    def convex_hull(self, *others: Any) -> Polytope:
        """The convex hull of this set and ``others`` (bounded sets, via vertices, ``dim <= 10``).

        Parameters
        ----------
        *others : Polytope
            Sets of the same dimension; empty ones are ignored.

        Raises
        ------
        InvalidParameterError
            If a set is unbounded.
        """
        return hull(self, *others)

    def project(self, dims: Any, method: str = "auto") -> Polytope:
        """The projection ``{x[dims] : x in P}`` (coordinates in the order given).

        Parameters
        ----------
        dims : sequence of int
            Coordinates to keep (distinct, in ``0 .. dim-1``).
        method : {"auto", "vertices", "fourier_motzkin"}, default "auto"
            "vertices": hull of the projected vertices (bounded, ``dim <= 10``; exact).
            "fourier_motzkin": elimination with redundancy removal after each step (exact,
            unbounded allowed, rows can grow quickly beyond a few eliminated coordinates).
            "auto": vertices when bounded and ``dim <= 10``, else Fourier-Motzkin.
        """
        owner = "Polytope.project"
        if isinstance(dims, (int, np.integer)):
            dims = [dims]
        try:
            keep = [int(j) for j in dims]
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"dims of {owner} must be a sequence of ints; got {dims!r}.") from exc
        if not keep or len(set(keep)) != len(keep) or min(keep) < 0 or max(keep) >= self.dim:
            raise InvalidParameterError(
                f"dims of {owner} must be distinct coordinates in 0..{self.dim - 1}; got {keep}.")
        if method not in ("auto", "vertices", "fourier_motzkin"):
            raise InvalidParameterError(
                f"The 'method' parameter of {owner} must be one of 'auto', 'vertices', 'fourier_motzkin'. "
                f"Got {method!r} instead.")
        if self.is_empty():
            return Polytope._empty(len(keep))
        use_vertices = method == "vertices" or (
            method == "auto" and self.dim <= MAX_VERTEX_DIM and self.is_bounded())
        if use_vertices:
            return Polytope.from_vertices(self.vertices()[:, keep])
        red = ops.fourier_motzkin(self._A, self._b, keep)
        return Polytope._empty(len(keep)) if red is None else Polytope(*red)

    # ------------------------------------------------------------------ inclusion
    def __le__(self, other: Any) -> bool:
        if not isinstance(other, Polytope) and not hasattr(other, "to_polytope"):
            return NotImplemented
        Q = _as_set(other, "other", "Polytope.__le__", self.dim)
        return self.is_subset(Q)

    def __ge__(self, other: Any) -> bool:
        if not hasattr(other, "support"):
            return NotImplemented
        if getattr(other, "dim", self.dim) != self.dim:
            raise DimensionError(f"other has dimension {other.dim} but the polytope has dim={self.dim}.")
        A, b = ops.finite_rows(self._A, self._b)
        if A.shape[0] == 0:
            return True
        h = np.asarray(other.support(A), dtype=np.float64).reshape(-1)
        margins, scale = value_margins(A, b, h)
        return passes(margins, scale, TOL)

    def is_subset(self, other: Any, tol: float | None = None) -> bool:
        """True if this set lies inside ``other``: ``h_P(a_i) <= b_i`` for every row of ``other``.

        Passes when every unit margin ``(b_i - h_P(a_i)) / |a_i|`` is at least ``-tol * scale``, the
        scale being the largest ``|b_i| / |a_i|`` and ``|h_P(a_i)| / |a_i|`` (module ``_tolerance``).

        Parameters
        ----------
        other : Polytope
            The candidate superset.
        tol : float, optional
            Relative tolerance (default ``1e-7``).
        """
        Q = _as_set(other, "other", "Polytope.is_subset", self.dim)
        tol_ = check_tol(tol, "Polytope.is_subset")
        A, b = ops.finite_rows(Q._A, Q._b)
        if A.shape[0] == 0:
            return True
        h = self._support(A)
        margins, scale = value_margins(A, b, h)
        return passes(margins, scale, tol_)

    # ------------------------------------------------------------------ plotting
    def plot(self, ax: Any = None, **style: Any) -> Any:
        """Draw the set: a filled polygon in 2-D, shaded faces in 3-D (bounded sets only).

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Where to draw (an Axes3D for 3-D sets); default a new ``matplotlib.figure.Figure``.
        **style
            Passed to ``matplotlib.patches.Polygon`` (2-D) or ``Poly3DCollection`` (3-D), for
            example ``facecolor``, ``edgecolor``, ``alpha``.

        Returns
        -------
        matplotlib Axes
        """
        from ._polytope_plot import plot_polytope

        return plot_polytope(self, ax, style)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim}, halfspaces={self._A.shape[0]})"


from ._polytope_box import Box  # noqa: E402  (Box subclasses Polytope; imported last)
from ._polytope_combine import _minkowski, hull  # noqa: E402
