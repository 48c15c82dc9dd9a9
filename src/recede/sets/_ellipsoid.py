"""Ellipsoids ``{x : (x - c)' S^{-1} (x - c) <= 1}`` given by centre c and shape matrix S.

The shape matrix convention is the one that makes linear maps and support functions simple:
``M @ E`` has shape ``M S M'`` and ``h(d) = c'd + sqrt(d' S d)``. A Lyapunov level set
``{x : x' P x <= level}`` is ``Ellipsoid.from_level_set(P, level)``, whose shape is ``level P^{-1}``.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import view
from .._validate import as_float, as_matrix, as_vector, as_weight, check_psd, checked_keywords
from ..errors import DimensionError, InvalidParameterError
from ._centred import CentredSet, fill_polygon
from ._centred import frozen_copy as _frozen
from ._polytope import Box
from ._tolerance import check_tol

FloatArray = NDArray[np.float64]

__all__ = ["Ellipsoid"]

_RANK_TOL = 1e-12  # eigenvalues below this fraction of the largest count as zero (degenerate axes)
_CORNER_LIMIT = 16  # inner_box enumerates the 2^(dim-1) box corners up to this dimension


class Ellipsoid(CentredSet):
    """The ellipsoid ``{x : (x - c)' S^{-1} (x - c) <= 1}`` = ``{c + S^{1/2} u : ||u||_2 <= 1}``.

    Parameters
    ----------
    center : array_like, shape (dim,)
        The centre c (finite).
    shape : array_like, shape (dim, dim)
        The shape matrix S: symmetric positive semidefinite. A singular S is allowed and gives a
        degenerate (flat) ellipsoid ``{c + S^{1/2} u : ||u|| <= 1}``, which lies in
        ``c + range(S)``; eigenvalues below 1e-12 times the largest count as zero. Such sets come
        from linear maps by singular matrices; their volume is 0.

    Raises
    ------
    InvalidParameterError
        NaN or infinite entries, S not symmetric (to 1e-9 relative) or with a negative eigenvalue.
    DimensionError
        ``center`` empty or not a vector, ``shape`` not (dim, dim).

    Notes
    -----
    Operators: ``M @ E`` (linear map, a matrix or a scalar), ``s * E``, ``-E``, ``E + v`` and
    ``E - v`` (translation), ``x in E``. The object is immutable; its arrays are read-only.
    """

    __slots__ = ("_center", "_shape", "_root", "_eigvals", "_eigvecs", "_rank")
    _center: FloatArray
    _shape: FloatArray
    _root: FloatArray
    _eigvals: FloatArray
    _eigvecs: FloatArray
    _rank: int
    _immutable = "Ellipsoid is immutable; build a new set instead."
    _fields = ("center", "shape")
    __array_ufunc__ = None  # so that ``M @ E`` and ``v + E`` reach the reflected methods

    @checked_keywords
    def __init__(self, center: Any, shape: Any) -> None:
        c = as_vector(center, "center", owner="Ellipsoid", broadcast=False)
        if c.shape[0] == 0:
            raise DimensionError("center of Ellipsoid must have at least one entry; got an empty array.")
        dim = c.shape[0]
        S = as_matrix(shape, "shape", owner="Ellipsoid", shape=(dim, dim), labels=("dim", "dim"))
        check_psd(S, "shape", owner="Ellipsoid")
        S = 0.5 * (S + S.T)
        lam, vecs = np.linalg.eigh(S)
        top = float(lam.max())
        lam = np.where(lam > _RANK_TOL * top, lam, 0.0) if top > 0 else np.zeros_like(lam)
        set_ = object.__setattr__
        set_(self, "_center", _frozen(c))
        set_(self, "_shape", _frozen(S))
        set_(self, "_eigvals", _frozen(lam))
        set_(self, "_eigvecs", _frozen(vecs))
        set_(self, "_root", _frozen((vecs * np.sqrt(lam)) @ vecs.T))
        set_(self, "_rank", int(np.count_nonzero(lam)))

    @classmethod
    @checked_keywords
    def from_level_set(cls, P: Any, level: float = 1.0, center: Any = None) -> Ellipsoid:
        """The sublevel set ``{x : (x - center)' P (x - center) <= level}``, i.e. shape ``level P^{-1}``.

        Parameters
        ----------
        P : array_like, shape (dim, dim)
            Symmetric positive definite (for example a Lyapunov or DARE solution).
        level : float, default 1.0
            The level, > 0.
        center : array_like, shape (dim,), optional
            The centre (the origin if omitted).

        Raises
        ------
        InvalidParameterError
            P not symmetric positive definite, or level <= 0.
        """
        owner = "Ellipsoid.from_level_set"
        mat = as_matrix(P, "P", owner=owner)
        if mat.shape[0] != mat.shape[1]:
            raise DimensionError(f"P of {owner} must be square; got shape {mat.shape}.")
        mat = as_weight(mat, "P", owner=owner, definite=True)
        lvl = as_float(level, "level", owner=owner, minimum=0.0, strict=True)
        dim = mat.shape[0]
        c = np.zeros(dim) if center is None else as_vector(center, "center", owner=owner, size=dim,
                                                           label="dim", broadcast=False)
        return cls(c, lvl * np.linalg.inv(mat))

    # ----------------------------------------------------------------- attributes
    shape: FloatArray = view("_shape", "The shape matrix S, shape (dim, dim).")
    rank: int = view("_rank", "Rank of the shape matrix (dim unless the ellipsoid is degenerate).")

    @property
    def is_degenerate(self) -> bool:
        """True if the shape matrix is singular (the ellipsoid has no interior)."""
        return self._rank < self.dim

    def __repr__(self) -> str:
        flat = "" if self._rank == self.dim else f", rank={self._rank}"
        return f"Ellipsoid(dim={self.dim}{flat})"

    # ----------------------------------------------------------------- algebra (see CentredSet)
    def _add_set(self, other: Any) -> Any:
        if isinstance(other, Ellipsoid):
            raise TypeError(
                "The Minkowski sum of two ellipsoids is not an ellipsoid; add their support "
                "functions, or outer-approximate (for example by zonotopes or boxes)."
            )
        return NotImplemented

    def _scaled(self, s: float) -> FloatArray:
        return s * s * self._shape

    def _mapped(self, M: FloatArray) -> FloatArray:
        image = M @ self._shape @ M.T
        return 0.5 * (image + image.T)

    def _spread(self, d: FloatArray) -> Any:  # sqrt(d' S d) = |S^{1/2} d|
        return np.linalg.norm(d @ self._root, axis=1) if d.ndim == 2 else np.linalg.norm(self._root @ d)

    # ----------------------------------------------------------------- queries
    def _gauge(self, R: FloatArray) -> tuple[FloatArray, FloatArray]:
        """For rows r of R: sqrt(r' S^+ r), and the norm of r's part outside range(S)."""
        coords = R @ self._eigvecs
        inside = self._eigvals > 0
        quad = np.sum(coords[:, inside] ** 2 / self._eigvals[inside], axis=1)
        off = np.linalg.norm(coords[:, ~inside], axis=1)
        return np.sqrt(quad), off

    @checked_keywords
    def contains(self, x: Any, tol: float | None = None) -> bool | NDArray[np.bool_]:
        """True if ``sqrt((x - c)' S^{-1} (x - c)) <= 1 + tol``, the tolerance of ``recede.sets``.

        The gauge is already relative to the ellipsoid's size. For a degenerate ellipsoid S^{-1} is the
        pseudo-inverse and ``x - c`` must also lie in ``range(S)`` to within ``tol * scale`` (Euclidean
        distance), ``scale`` the larger of the ellipsoid's size (``|c|_inf`` plus its largest semi-axis) and
        ``|x|_inf``.

        Parameters
        ----------
        x : array_like, shape (dim,) or (k, dim)
            One point, or k points as rows (then a boolean array of shape (k,) is returned).
        tol : float, optional
            Relative tolerance, default ``1e-7`` (0: exact).
        """
        tol_ = check_tol(tol, "Ellipsoid.contains")
        size = float(np.max(np.abs(self._center), initial=0.0)) + float(np.sqrt(np.max(self._eigvals, initial=0.0)))
        if np.ndim(x) == 2:
            pts = as_matrix(x, "x", owner="Ellipsoid.contains", shape=(None, self.dim),
                            labels=("k", "dim"))
            gauge, off = self._gauge(pts - self._center)
            scale = np.maximum(size, np.max(np.abs(pts), axis=1, initial=0.0))
            return (gauge <= 1.0 + tol_) & (off <= tol_ * scale)
        point = as_vector(x, "x", owner="Ellipsoid.contains", size=self.dim, label="dim",
                          broadcast=False)
        gauge, off = self._gauge((point - self._center)[None, :])
        scale_1 = max(size, float(np.max(np.abs(point), initial=0.0)))
        return bool(gauge[0] <= 1.0 + tol_ and off[0] <= tol_ * scale_1)

    def __contains__(self, x: Any) -> bool:
        return bool(self.contains(x))

    def volume(self) -> float:
        """``pi^(dim/2) / Gamma(dim/2 + 1) * sqrt(det S)``; 0 for a degenerate ellipsoid."""
        if self.is_degenerate:
            return 0.0
        n = self.dim
        log_ball = 0.5 * n * math.log(math.pi) - math.lgamma(0.5 * n + 1.0)
        return float(math.exp(log_ball + 0.5 * float(np.sum(np.log(self._eigvals)))))

    def interval_hull(self) -> Box:
        """The smallest box containing E: ``c -/+ sqrt(diag(S))``."""
        radius = np.sqrt(np.clip(np.diag(self._shape), 0.0, None))
        return Box(self._center - radius, self._center + radius)

    def inner_box(self) -> Box:
        """An axis-aligned box inside E, centred at c, with the interval hull's aspect ratio.

        The interval hull is shrunk about c by the largest factor that keeps every corner in E
        (corners enumerated for dim <= 16; above that the factor ``1 / sqrt(dim lambda_max(D S^{-1}
        D))``, D = diag of the hull radii, which is safe but can be smaller). For an axis-aligned
        ellipsoid (diagonal S) this is the maximum-volume inscribed box, half-widths
        ``sqrt(S_ii / dim)``. For a degenerate ellipsoid whose hull corners leave ``range(S)``,
        the box is the single point c.
        """
        radius = np.sqrt(np.clip(np.diag(self._shape), 0.0, None))
        if not np.any(radius > 0):
            return Box(self._center, self._center)
        n = self.dim
        if n <= _CORNER_LIMIT:
            signs = np.array(list(itertools.product([-1.0, 1.0], repeat=n - 1)))
            corners = np.hstack([np.ones((signs.shape[0], 1)), signs]) * radius
            gauge, off = self._gauge(corners)
            scale_off = np.linalg.norm(corners, axis=1)
            if np.any(off > 1e-9 * scale_off):
                return Box(self._center, self._center)
            factor = 1.0 / float(gauge.max())
        else:
            if self.is_degenerate:
                return Box(self._center, self._center)
            inv = (self._eigvecs / self._eigvals) @ self._eigvecs.T
            scaled = radius[:, None] * inv * radius[None, :]
            factor = 1.0 / math.sqrt(n * float(np.linalg.eigvalsh(scaled).max()))
        half = factor * radius
        return Box(self._center - half, self._center + half)

    @checked_keywords
    def boundary_points(self, n_points: int = 200) -> FloatArray:
        """Points ``c + S^{1/2} (cos t, sin t)`` on the boundary of a 2-D ellipsoid, shape (n_points, 2).

        Parameters
        ----------
        n_points : int, default 200
            Number of points (evenly spaced in t, the first repeated as the last).
        """
        if self.dim != 2:
            raise DimensionError(
                f"Ellipsoid.boundary_points needs a 2-D ellipsoid; this one has dim={self.dim}."
            )
        if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 3:
            raise InvalidParameterError(
                "The 'n_points' parameter of Ellipsoid.boundary_points must be an int >= 3. "
                f"Got {n_points!r} instead."
            )
        t = np.linspace(0.0, 2.0 * np.pi, int(n_points))
        return self._center + np.column_stack([np.cos(t), np.sin(t)]) @ self._root.T

    def plot(self, ax: Any = None, n_points: int = 200, **style: Any) -> Any:
        """Draw a 2-D ellipsoid as a filled ellipse and return the axes.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw on; a new Figure with one Axes is created if omitted.
        n_points : int, default 200
            Points on the boundary polygon.
        **style
            Passed to ``matplotlib.patches.Polygon`` (default ``alpha=0.4``).

        Raises
        ------
        DimensionError
            The ellipsoid is not 2-D.
        """
        if self.dim != 2:
            raise DimensionError(f"Ellipsoid.plot draws 2-D ellipsoids; this one has dim={self.dim}.")
        return fill_polygon(ax, self.boundary_points(n_points), style)
