"""The algebra shared by the sets written as a centre plus a centred part: Zonotope and Ellipsoid.

A set ``c + E`` (E symmetric about 0, stored as the constructor's second argument: generators or a shape
matrix) maps as ``M (c + E) + t = (M c + t) + M E``; a subclass says how its part maps (``_mapped``) and
scales (``_scaled``), and what adding another set gives (``_add_set``).
"""

from __future__ import annotations

from numbers import Real
from typing import Any, Self

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen, view
from .._validate import as_float, as_matrix, as_vector, reject_unknown_keywords

FloatArray = NDArray[np.float64]

__all__ = ["CentredSet", "frozen_copy", "fill_polygon"]

_POINTS = (Real, np.ndarray, list, tuple)  # what a translation may be given as


def frozen_copy(arr: Any) -> FloatArray:
    """A read-only float64 copy."""
    out = np.array(arr, dtype=np.float64)
    out.flags.writeable = False
    return out


def fill_polygon(ax: Any, points: FloatArray, style: dict[str, Any]) -> Any:
    """Draw ``points`` (rows, 2-D) as a filled polygon (a dot for a single point) on ``ax`` (a new Figure's
    Axes when None), default ``alpha=0.4``; return the axes."""
    from matplotlib.patches import Polygon as PolygonPatch

    if ax is None:
        from matplotlib.figure import Figure

        ax = Figure().add_subplot()
    style.setdefault("alpha", 0.4)
    if points.shape[0] == 1:
        ax.plot(points[:, 0], points[:, 1], "o", **{k: v for k, v in style.items() if k != "alpha"})
    else:
        ax.add_patch(PolygonPatch(points, closed=True, **style))
    ax.update_datalim(points)
    ax.autoscale_view()
    return ax


class CentredSet(Frozen):
    """``c + E``: translation, negation, scaling, linear and affine maps (the constructor is ``(c, part)``)."""

    __slots__ = ()
    _center: FloatArray

    center: FloatArray = view("_center", "The centre c, shape (dim,).")

    @property
    def dim(self) -> int:
        """Dimension of the ambient space."""
        return int(self._center.shape[0])

    def _new(self, center: FloatArray, part: FloatArray) -> Self:
        """A set of this class from its constructor arguments."""
        return type(self)(center, part)  # type: ignore[call-arg]  # (the subclasses' constructor)

    def _part(self) -> FloatArray:
        """The centred part as the constructor takes it (the second of ``_fields``)."""
        return getattr(self, "_" + self._fields[1])  # type: ignore[index]

    def _scaled(self, s: float) -> FloatArray:
        """The part of ``s E``."""
        raise NotImplementedError  # pragma: no cover

    def _mapped(self, M: FloatArray) -> FloatArray:
        """The part of ``M E``."""
        raise NotImplementedError  # pragma: no cover

    def _spread(self, d: FloatArray) -> Any:
        """``max_{e in E} d'e`` for one direction (dim,) or for each row of (k, dim)."""
        raise NotImplementedError  # pragma: no cover

    def _add_set(self, other: Any) -> Any:
        """``self + other`` for a set ``other`` (NotImplemented: not a set this class adds)."""
        return NotImplemented

    def _vector(self, value: Any, what: str) -> FloatArray:
        return as_vector(value, what, owner=type(self).__name__, size=self.dim, label="dim",
                         broadcast=self.dim == 1)

    def __add__(self, other: Any) -> Self:
        added = self._add_set(other)
        if added is not NotImplemented:
            return added
        if isinstance(other, _POINTS):
            return self._new(self._center + self._vector(other, "translation"), self._part())
        return NotImplemented

    __radd__ = __add__

    def __sub__(self, other: Any) -> Self:
        if isinstance(other, _POINTS):
            return self._new(self._center - self._vector(other, "translation"), self._part())
        return NotImplemented

    def __rsub__(self, other: Any) -> Self:
        if isinstance(other, _POINTS):
            return self._new(self._vector(other, "translation") - self._center, self._scaled(-1.0))
        return NotImplemented

    def __neg__(self) -> Self:
        return self._new(-self._center, self._scaled(-1.0))

    def __mul__(self, scalar: Any) -> Self:
        if isinstance(scalar, (Real, np.number)) and not isinstance(scalar, bool):
            s = as_float(scalar, "scalar", owner=f"{type(self).__name__}.__mul__")
            return self._new(s * self._center, self._scaled(s))
        return NotImplemented

    __rmul__ = __mul__

    def __rmatmul__(self, M: Any) -> Self:
        if np.ndim(M) == 0:
            return self * float(M) if isinstance(M, (Real, np.number)) else NotImplemented
        mat = as_matrix(M, "M", owner=f"the linear map M @ {type(self).__name__}", shape=(None, self.dim),
                        labels=("rows", "dim"))
        return self._new(mat @ self._center, self._mapped(mat))

    def affine_map(self, M: Any, t: Any = None, **unknown: Any) -> Self:
        """The image ``{M x + t : x in the set}``.

        Parameters
        ----------
        M : array_like, shape (rows, dim), or a scalar
            The linear part.
        t : array_like, shape (rows,), optional
            The translation (zero if omitted).
        """
        if unknown:  # named for the subclass (Zonotope.affine_map), as checked_keywords would
            reject_unknown_keywords(f"{type(self).__name__}.affine_map", unknown, ("M", "t"))
        image = M @ self if np.ndim(M) else self * M
        return image if t is None else image + t

    # -- queries ----------------------------------------------------------------------------------
    def support(self, d: Any) -> float | FloatArray:
        """The support function ``h(d) = max_{x in the set} d'x = c'd + max_{e in E} d'e``.

        Parameters
        ----------
        d : array_like, shape (dim,) or (k, dim)
            One direction, or k directions as rows.

        Returns
        -------
        float or ndarray of shape (k,)
        """
        owner = f"{type(self).__name__}.support"
        if np.ndim(d) == 2:
            dirs = as_matrix(d, "d", owner=owner, shape=(None, self.dim), labels=("k", "dim"))
            return dirs @ self._center + self._spread(dirs)
        vec = as_vector(d, "d", owner=owner, size=self.dim, label="dim", broadcast=False)
        return float(vec @ self._center + self._spread(vec))
