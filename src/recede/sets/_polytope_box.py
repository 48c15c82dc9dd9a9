"""Box: the axis-aligned Polytope, with closed forms where they are cheap."""

from __future__ import annotations

from typing import Any

import numpy as np

from .._frozen import view
from .._validate import as_bounds, as_float, as_vector
from ..errors import DimensionError, InvalidParameterError
from ._polytope import FloatArray, Polytope, _frozen

__all__ = ["Box"]


class Box(Polytope):
    """The axis-aligned box ``{x : lo <= x <= hi}``; infinite entries are allowed.

    Parameters
    ----------
    lo, hi : array_like, shape (dim,)
        Lower and upper bounds, ``lo <= hi`` entrywise.
    """

    __slots__ = ("_lo", "_hi")
    _lo: FloatArray
    _hi: FloatArray
    _fields = ("lo", "hi")

    def __init__(self, lo: Any, hi: Any) -> None:
        lo_arr = as_vector(lo, "lo", owner="Box", allow_inf=True)
        lo_, hi_ = as_bounds((lo_arr, hi), "bounds", owner="Box", size=lo_arr.shape[0])
        eye = np.eye(lo_.shape[0])
        super().__init__(np.vstack([eye, -eye]), np.concatenate([hi_, -lo_]))
        object.__setattr__(self, "_lo", _frozen(lo_))
        object.__setattr__(self, "_hi", _frozen(hi_))

    lo: FloatArray = view("_lo", "Lower bounds, shape (dim,).")
    hi: FloatArray = view("_hi", "Upper bounds, shape (dim,).")

    def _support(self, D: FloatArray) -> FloatArray:
        with np.errstate(invalid="ignore"):
            up = np.where(D > 0, D * self._hi, 0.0)
            down = np.where(D < 0, D * self._lo, 0.0)
        return np.sum(up + down, axis=1)

    def is_empty(self) -> bool:
        """False: a Box always holds ``lo <= hi``."""
        return False

    def is_bounded(self) -> bool:
        """True if every bound is finite."""
        return bool(np.all(np.isfinite(self._lo)) and np.all(np.isfinite(self._hi)))

    def chebyshev_center(self) -> tuple[FloatArray, float]:
        """Centre of the box and half its smallest side (closed form; see Polytope)."""
        if not self.is_bounded():
            return super().chebyshev_center()
        return 0.5 * (self._lo + self._hi), float(0.5 * np.min(self._hi - self._lo))

    def vertices(self) -> FloatArray:
        """The ``2^k`` corners (``k`` sides of nonzero width; closed form, ``dim <= 16``)."""
        if not self.is_bounded():
            raise InvalidParameterError(f"{self!r} is unbounded: it has no vertex representation.")
        if self.dim > 16:
            raise DimensionError(f"Box.vertices is limited to dim <= 16; this box has dim={self.dim}.")
        cached = self._cache.get("vertices")
        if cached is None:
            axes = [np.unique([lo, hi]) for lo, hi in zip(self._lo, self._hi)]
            grid = np.meshgrid(*axes, indexing="ij")
            cached = _frozen(np.column_stack([g.reshape(-1) for g in grid]))
            self._cache["vertices"] = cached
        verts: FloatArray = cached
        return verts

    def volume(self) -> float:
        """Product of the side lengths (closed form)."""
        return float(np.prod(self._hi - self._lo))

    def minimal(self, tol: float = 1e-9) -> Polytope:
        """The box itself when all bounds are finite (already irredundant); see Polytope."""
        as_float(tol, "tol", owner="Box.minimal", minimum=0.0)
        if self.is_bounded() and np.all(self._hi > self._lo):
            return self
        return super().minimal(tol)

    def pontryagin_difference(self, other: Any, through: Any = None) -> Polytope:
        """Closed form for a Box ``other`` without ``through`` (``[lo - lo_Q, hi - hi_Q]``); see Polytope."""
        if through is not None:
            return super().pontryagin_difference(other, through)
        if isinstance(other, Box) and other.dim == self.dim:
            lo, hi = self._lo - other._lo, self._hi - other._hi
            with np.errstate(invalid="ignore"):
                lo = np.where(np.isinf(self._lo), self._lo, lo)
                hi = np.where(np.isinf(self._hi), self._hi, hi)
            if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or np.any(lo > hi) or np.any(lo == np.inf) \
                    or np.any(hi == -np.inf):
                return super().pontryagin_difference(other)
            return Box(lo, hi)
        return super().pontryagin_difference(other)

    def __and__(self, other: Any) -> Polytope:
        if isinstance(other, Box) and other.dim == self.dim:
            lo, hi = np.maximum(self._lo, other._lo), np.minimum(self._hi, other._hi)
            if np.all(lo <= hi):
                return Box(lo, hi)
        return super().__and__(other)

    def _translate(self, t: FloatArray) -> Polytope:
        return Box(self._lo + t, self._hi + t)

    def linear_map(self, M: Any) -> Polytope:
        """Closed form for a scalar ``M`` (a Box again); see Polytope."""
        if np.ndim(M) == 0:
            s = as_float(M, "M", owner="Box.linear_map")
            with np.errstate(invalid="ignore"):
                a, c = s * self._lo, s * self._hi
            if s == 0.0:
                return Box(np.zeros(self.dim), np.zeros(self.dim))
            return Box(np.minimum(a, c), np.maximum(a, c))
        return super().linear_map(M)

    def __repr__(self) -> str:
        return f"Box(lo={self._lo.tolist()}, hi={self._hi.tolist()})"
