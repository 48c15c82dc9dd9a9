"""The one tolerance policy of recede.sets: checks are relative to the size of the data.

Every yes/no question the sets answer in floating point (``x in P``, ``P.contains``, ``P <= Q``,
``P >= Q``, ``P.is_subset``, ``P.is_empty``, ``is_invariant``) compares a *margin* with an allowance:

- the margin of a row ``a' x <= b`` is its signed Euclidean slack ``(b - a' x) / |a|`` (for inclusion,
  ``(b - h_P(a)) / |a|``; for invariance, ``(b - h_S(A_cl' a) - h_W(a)) / |a|``), so that scaling a row
  changes nothing;
- the allowance is ``tol * scale``, where ``scale`` is the size of the data the check reads: the largest
  ``|b_i| / |a_i|`` of the rows involved (the distance of the farthest hyperplane from the origin) and the
  largest ``|x_j|`` of the points or support values compared with them;
- a check passes when every margin is at least ``-tol * scale``; ``tol`` defaults to :data:`TOL`.

So a margin of ``-3e-9`` on data of unit size (rounding, LP feasibility tolerances) passes, while a
violation of ``1e-4`` of the data's size fails, whatever the units. ``tol=0`` asks for exact
comparisons. Results that carry margins (:class:`recede.sets.InvarianceCertificate`) report the worst
margin, the scale and the tolerance, so ``worst / scale`` is the relative margin found.

Vertex and facet enumeration use a finer geometric tolerance, :data:`GEOMETRY_TOL` (relative to the set's
size): below it two vertices are one point and a row is tight at a vertex.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_float

FloatArray = NDArray[np.float64]

__all__: list[str] = []

#: Default relative tolerance of every set check (membership, inclusion, emptiness, invariance).
TOL = 1e-7

#: Relative tolerance of vertex/facet enumeration: tight rows, merged points, feasibility of a vertex.
GEOMETRY_TOL = 1e-9


def check_tol(tol: Any, owner: str, *, signed: bool = False) -> float:
    """``tol`` as a float (``None``: the default :data:`TOL`); ``>= 0`` unless ``signed``.

    A negative tolerance (membership only) asks for a margin of ``|tol| * scale`` inside every row.
    """
    if tol is None:
        return TOL
    return as_float(tol, "tol", owner=owner, minimum=None if signed else 0.0)


def row_norms(A: FloatArray) -> FloatArray:
    """Euclidean row norms, 1 for zero rows (whose margin is then the offset itself)."""
    norms = np.linalg.norm(A, axis=1)
    return np.where(norms > 0, norms, 1.0)


def offset_scale(b: FloatArray, norms: FloatArray) -> float:
    """``max |b_i| / |a_i|`` over the finite offsets (0 if there are none): the size of ``{A x <= b}``."""
    finite = np.isfinite(b)
    return float(np.max(np.abs(b[finite]) / norms[finite], initial=0.0))


def point_margins(A: FloatArray, b: FloatArray, X: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit margins ``(b_i - a_i' x) / |a_i|`` of k points (rows of X), shape (k, m), and each point's scale.

    The scale of point x is ``max(offset_scale, |x|_inf)``. Rows with ``b_i = +inf`` get ``+inf``.
    """
    norms = row_norms(A)
    with np.errstate(invalid="ignore"):
        M = (b[None, :] - X @ A.T) / norms[None, :]
    scale = np.maximum(offset_scale(b, norms), np.max(np.abs(X), axis=1, initial=0.0))
    return M, scale


def value_margins(A: FloatArray, b: FloatArray, values: FloatArray) -> tuple[FloatArray, float]:
    """Unit margins ``(b_i - values_i) / |a_i|`` (values: ``a_i' x`` or a support value) and their scale.

    The scale is the largest ``|b_i| / |a_i|`` and ``|values_i| / |a_i|`` over the finite entries.
    """
    norms = row_norms(A)
    with np.errstate(invalid="ignore"):
        margins = (b - values) / norms
    finite = np.isfinite(values)
    scale = max(offset_scale(b, norms), float(np.max(np.abs(values[finite]) / norms[finite], initial=0.0)))
    return margins, scale


def passes(margins: FloatArray, scale: Any, tol: float) -> Any:
    """Every margin (along the last axis) at least ``-tol * scale``."""
    scale = np.asarray(scale, dtype=np.float64)
    return np.all(margins >= -tol * scale[..., None], axis=-1) if margins.ndim > 1 else \
        bool(np.all(margins >= -tol * float(scale)))
