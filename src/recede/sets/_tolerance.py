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


def check_tol(tol: Any, owner: str) -> float:
    """``tol`` as a float >= 0 (``None`` means the default :data:`TOL`)."""
    return TOL if tol is None else as_float(tol, "tol", owner=owner, minimum=0.0)


def unit_rows(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(A / |a|, b / |a|, |a|)`` for the rows of nonzero norm and finite offset (others dropped)."""
    norms = np.linalg.norm(A, axis=1)
    keep = (norms > 0) & np.isfinite(b)
    return A[keep] / norms[keep, None], b[keep] / norms[keep], norms[keep]


def data_scale(b_unit: FloatArray, *values: Any) -> float:
    """``max(|b_i|)`` over unit-norm offsets and ``max |v|`` over the other arrays (0 if all are empty)."""
    parts = [np.abs(np.asarray(b_unit, dtype=np.float64)).reshape(-1)]
    parts += [np.abs(np.asarray(v, dtype=np.float64)).reshape(-1) for v in values]
    flat = np.concatenate(parts) if parts else np.zeros(0)
    flat = flat[np.isfinite(flat)]
    return float(flat.max()) if flat.size else 0.0


def row_margins(A: FloatArray, b: FloatArray, values: FloatArray) -> tuple[FloatArray, float]:
    """Unit margins ``(b_i - values_i) / |a_i|`` of rows ``a_i' x <= b_i`` and their data scale.

    ``values`` are the left-hand sides (``a_i' x`` or a support value ``h(a_i)``). Zero rows give the
    margin ``b_i - values_i`` itself (a zero row holds iff ``0 <= b_i``). Rows with ``b_i = +inf`` get
    ``+inf``.
    """
    norms = np.linalg.norm(A, axis=-1)
    safe = np.where(norms > 0, norms, 1.0)
    with np.errstate(invalid="ignore"):
        margins = np.where(np.isposinf(b), np.inf, (b - values) / safe)
    finite_b = np.where(np.isfinite(b), b, 0.0) / safe
    finite_v = np.where(np.isfinite(values), values, 0.0) / safe
    return margins, data_scale(finite_b, finite_v)


def passes(margins: FloatArray, scale: float, tol: float) -> bool:
    """Every margin at least ``-tol * scale``."""
    return bool(np.all(margins >= -tol * scale))
