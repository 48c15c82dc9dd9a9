"""The hard constraints a Monte Carlo run is checked against, as normalised rows ``G z <= g``.

The rows come from the controller's ``constraint_specs()`` (the protocol): every hard, soft or chance
constraint on ``x``, ``u``, ``du`` or ``y``, a bound as one row per finite side (upper then lower, channel
by channel), a set as its rows; a tightened set is the design's own margin and is not checked (the robust
controllers report the constraints as given as hard ones). A foreign controller without the protocol may
expose ``constraint_sets`` (a mapping ``{"x", "u", "y", "du"} -> set``) or ``bounds``
(``{"u", "du", "y", "x"} -> (lo, hi)``). Every row is scaled to a unit normal, so a violation magnitude is the Euclidean distance of the
sample outside the row's half-space (for a bound, simply the excess over it).

What is checked (as in :func:`recede.simulate`'s metrics): ``x`` and ``y`` on samples 1..T of the
plant (sample 0 is the initial condition, which no controller can change), ``u`` on the commanded
moves 0..T-1 and ``du`` on ``u_t - u_{t-1}`` with ``u_{-1} = u0``. A sample violates a row when its
excess is above ``VIOLATION_TOLERANCE * max(1, |g|)`` (solver round-off is not a violation).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import describe
from ..errors import DimensionError, InvalidParameterError
from ..sets import Polytope, Zonotope
from ._metrics import VIOLATION_TOLERANCE

#: The kinds of constraint a closed loop is judged against (a tightened set is the design's own margin).
JUDGED = ("hard", "soft", "chance")

__all__ = ["ConstraintRows", "constraint_rows", "KINDS", "JUDGED"]

FloatArray = NDArray[np.float64]

#: Constraint kinds in the order they are reported.
KINDS = ("x", "u", "du", "y")


@dataclass(frozen=True, eq=False)
class ConstraintRows(Frozen):
    """The rows ``G z <= g`` of one constraint set, each with unit-norm ``G[j]``.

    Attributes
    ----------
    kind : str
        ``"x"``, ``"u"``, ``"du"`` or ``"y"``.
    G : ndarray, shape (rows, n)
        Unit-norm row normals.
    g : ndarray, shape (rows,)
        Offsets.
    labels : tuple of str
        One readable label per row, such as ``"velocity <= 2"`` or ``"0.707 x1 + 0.707 x2 <= 1"``.
    tolerance : ndarray, shape (rows,)
        Excess below which a sample counts as satisfied: ``VIOLATION_TOLERANCE * max(1, |g|)``.
    source : str
        ``"constraint_sets"`` or ``"bounds"``.
    """

    __slots__ = ("kind", "G", "g", "labels", "tolerance", "source")
    kind: str
    G: FloatArray
    g: FloatArray
    labels: tuple[str, ...]
    tolerance: FloatArray
    source: str

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return int(self.g.shape[0])

    def excess(self, Z: FloatArray) -> FloatArray:
        """``G z_t - g`` for each row ``z_t`` of ``Z`` (shape (T, rows)); positive means outside."""
        out: FloatArray = Z @ self.G.T - self.g
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description of the rows."""
        return {"kind": self.kind, "source": self.source, "labels": list(self.labels),
                "G": self.G.tolist(), "g": self.g.tolist()}


def _frozen(arr: FloatArray) -> FloatArray:
    arr.flags.writeable = False
    return arr


def _format(value: float) -> str:
    return f"{value:.4g}"


def _label(a: FloatArray, b: float, names: Sequence[str]) -> str:
    nonzero = np.flatnonzero(np.abs(a) > 1e-12)
    if nonzero.size == 1:
        i = int(nonzero[0])
        coefficient = a[i]
        bound = b / coefficient
        return f"{names[i]} {'<=' if coefficient > 0 else '>='} {_format(bound)}"
    terms = []
    for index in nonzero.tolist():
        c = a[index]
        sign = "-" if c < 0 else "+"
        terms.append(f"{sign} {_format(abs(c))} {names[index]}")
    text = " ".join(terms)
    text = text[2:] if text.startswith("+ ") else "-" + text[2:]
    return f"{text} <= {_format(b)}"


def _rows(kind: str, G: FloatArray, g: FloatArray, names: Sequence[str], source: str) -> ConstraintRows:
    finite = np.isfinite(g)
    G, g = G[finite], g[finite]
    norms = np.linalg.norm(G, axis=1)
    useful = norms > 0
    if np.any(~useful & (g < 0)):
        raise InvalidParameterError(
            f"The {kind} constraint set of the controller is empty (a row 0 <= b with b < 0).")
    G, g, norms = G[useful], g[useful], norms[useful]
    G = G / norms[:, None]
    g = g / norms
    labels = tuple(_label(G[j], float(g[j]), names) for j in range(G.shape[0]))
    tolerance = VIOLATION_TOLERANCE * np.maximum(1.0, np.abs(g))
    return ConstraintRows(kind, _frozen(np.ascontiguousarray(G)), _frozen(g), labels, _frozen(tolerance), source)


def constraint_rows(controller: Any, sizes: Mapping[str, int], names: Mapping[str, Sequence[str]],
                    owner: str) -> dict[str, ConstraintRows]:
    """The rows to check, per kind (kinds without rows are left out)."""
    result: dict[str, ConstraintRows] = {}
    read = getattr(controller, "constraint_specs", None)
    if callable(read):
        return _from_specs(read(), sizes, names)
    sets = getattr(controller, "constraint_sets", None)
    if sets is not None:
        if not isinstance(sets, Mapping):
            raise InvalidParameterError(
                f"controller.constraint_sets must be a mapping of 'x', 'u', 'du', 'y' to sets; got {describe(sets)}.")
        for kind, S in sets.items():
            if kind not in KINDS:
                raise InvalidParameterError(
                    f"controller.constraint_sets has unknown key {kind!r}; {owner} checks {', '.join(KINDS)}.")
            if S is None:
                continue
            if isinstance(S, Zonotope):
                S = S.to_polytope()
            if not isinstance(S, Polytope):
                raise InvalidParameterError(
                    f"controller.constraint_sets[{kind!r}] must be a Polytope, Box or Zonotope; got {describe(S)}.")
            size = sizes["u" if kind == "du" else kind]
            if S.dim != size:
                raise DimensionError(
                    f"controller.constraint_sets[{kind!r}] has dimension {S.dim} but the plant has "
                    f"n{'u' if kind == 'du' else kind}={size}.")
            rows = _rows(kind, np.asarray(S.A, dtype=np.float64), np.asarray(S.b, dtype=np.float64),
                         names["u" if kind == "du" else kind], "constraint_sets")
            if rows.n_rows:
                result[kind] = rows
        return {kind: result[kind] for kind in KINDS if kind in result}
    bounds = getattr(controller, "bounds", None)
    if not isinstance(bounds, Mapping):
        return {}
    for kind in KINDS:
        pair = bounds.get(kind)
        if pair is None:
            continue
        lo = np.array(pair[0], dtype=np.float64).reshape(-1)
        hi = np.array(pair[1], dtype=np.float64).reshape(-1)
        size = sizes["u" if kind == "du" else kind]
        if lo.shape[0] != size or hi.shape[0] != size:
            continue  # a bound on an augmented model does not fit the plant; nothing to check
        eye = np.eye(size)
        G = np.vstack([eye, -eye])
        g = np.concatenate([hi, -lo])
        # order the rows channel by channel: upper then lower bound of each
        order = np.ravel(np.column_stack([np.arange(size), size + np.arange(size)]))
        rows = _rows(kind, G[order], g[order], names["u" if kind == "du" else kind], "bounds")
        if rows.n_rows:
            result[kind] = rows
    return result


def _bound_rows(lo: FloatArray, hi: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``G z <= g`` of ``lo <= z <= hi``, channel by channel: the upper bound, then the lower one."""
    size = lo.shape[0]
    eye = np.eye(size)
    order = np.ravel(np.column_stack([np.arange(size), size + np.arange(size)]))
    return np.vstack([eye, -eye])[order], np.concatenate([hi, -lo])[order]


def _from_specs(specs: Sequence[Any], sizes: Mapping[str, int], names: Mapping[str, Sequence[str]]
                ) -> dict[str, ConstraintRows]:
    """The rows of the hard, soft and chance constraints of ``specs`` (ConstraintSpec), per kind."""
    result: dict[str, ConstraintRows] = {}
    for kind in KINDS:
        size = sizes["u" if kind == "du" else kind]
        blocks: list[tuple[FloatArray, FloatArray]] = []
        for spec in specs:
            if spec.signal != kind or spec.kind not in JUDGED:
                continue
            S = spec.set.to_polytope() if isinstance(spec.set, Zonotope) else spec.set
            if isinstance(S, Polytope) and S.dim == size:
                blocks.append((np.asarray(S.A, dtype=np.float64), np.asarray(S.b, dtype=np.float64)))
            elif S is None and spec.lo is not None and np.size(spec.lo) == size:
                blocks.append(_bound_rows(np.asarray(spec.lo, dtype=np.float64).reshape(size),
                                          np.asarray(spec.hi, dtype=np.float64).reshape(size)))
        if blocks:
            rows = _rows(kind, np.vstack([G for G, _ in blocks]), np.concatenate([g for _, g in blocks]),
                         names["u" if kind == "du" else kind], "constraint_specs")
            if rows.n_rows:
                result[kind] = rows
    return result
