"""Constraints of DESIGN.md's linear MPC problem, and their resolution to a system's sizes."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import as_bounds, as_float, as_vector, describe
from ..errors import DimensionError, InvalidParameterError
from ..sets import Box, Polytope

FloatArray = NDArray[np.float64]

__all__ = ["Constraints", "ResolvedConstraints", "SoftSpec"]

_FIELDS = ("u", "du", "y", "x")
_SOFTABLE = ("y", "x")
_FIRST_STAGE = {"u": 0, "du": 0, "y": 1, "x": 1, "e": 1}  # stage index of row 0 of a per-stage field


def _is_staged(value: Any) -> bool:
    """Whether a field's value gives bounds per stage (a 2-D lo, hi or c)."""
    if isinstance(value, (tuple, list)):
        return any(v is not None and np.ndim(v) == 2 for v in value)
    return isinstance(value, np.ndarray) and value.ndim == 2


def _stage_rows(value: Any) -> list[Any]:
    """The per-stage value of each row of a 2-D field (1-D parts and scalars repeat on every row)."""
    if isinstance(value, (tuple, list)):
        rows = max(np.shape(v)[0] for v in value if v is not None and np.ndim(v) == 2)
        return [tuple(None if v is None else (np.asarray(v)[k] if np.ndim(v) == 2 else v) for v in value)
                for k in range(rows)]
    return list(np.asarray(value))


def _check_staged(value: Any, name: str) -> Any:
    """Check the form of a per-stage field: 2-D parts of one shape (N, n), each row valid bounds."""
    parts = list(value) if isinstance(value, (tuple, list)) else [value]
    if isinstance(value, (tuple, list)) and len(value) != 2:
        raise InvalidParameterError(
            f"Constraints.{name} must be a pair (lo, hi); got a {type(value).__name__} of length {len(value)}.")
    if any(v is not None and np.ndim(v) > 2 for v in parts):
        raise DimensionError(f"Constraints.{name} bounds must have shape (n,) or (N, n); got an array of "
                             f"{max(np.ndim(v) for v in parts if v is not None)} dimensions.")
    shapes = {np.shape(v) for v in parts if v is not None and np.ndim(v) == 2}
    if len(shapes) > 1:
        raise DimensionError(f"Constraints.{name} has per-stage lo and hi of shapes {sorted(shapes)}; "
                             "they must have the same shape (N, n).")
    (rows, cols), = shapes
    for v in parts:
        if v is not None and np.ndim(v) == 1 and np.size(v) != cols:
            raise DimensionError(f"Constraints.{name} has a per-stage side of shape ({rows}, {cols}) and a "
                                 f"vector of length {np.size(v)}; a vector must have length {cols}.")
    if rows < 1:
        raise DimensionError(f"Constraints.{name} per-stage bounds need at least one row; got shape "
                             f"({rows}, {cols}).")
    for k, row in enumerate(_stage_rows(value)):
        as_bounds(row, f"Constraints.{name} (row {k})", size=cols)
    return tuple(value) if isinstance(value, (tuple, list)) else np.array(value, dtype=np.float64)


def _check_stages(stages: Any) -> dict[str, tuple[int, ...]]:
    """Check ``stages``: field -> stage indices (>= 0 for u, du; >= 1 for y, x)."""
    if stages is None:
        return {}
    if not isinstance(stages, Mapping):
        raise InvalidParameterError(
            f"Constraints.stages must be a mapping such as {{'x': [1]}}; got {describe(stages)}.")
    out: dict[str, tuple[int, ...]] = {}
    for key, idx in stages.items():
        if key not in _FIRST_STAGE:
            raise InvalidParameterError(f"Constraints.stages keys must be among {tuple(_FIRST_STAGE)}; got {key!r}.")
        arr = np.atleast_1d(np.asarray(idx))
        if arr.ndim != 1 or arr.size == 0 or not np.issubdtype(arr.dtype, np.integer):
            raise InvalidParameterError(
                f"Constraints.stages[{key!r}] must be a non-empty list of integer stage indices; "
                f"got {describe(idx)}.")
        low = _FIRST_STAGE[key]
        if (arr < low).any():
            raise InvalidParameterError(
                f"Constraints.stages[{key!r}] indices must be >= {low} ({key} is constrained at "
                f"k = {low}..{'N-1' if low == 0 else 'N'}); got {arr.tolist()}.")
        out[key] = tuple(sorted({int(k) for k in arr}))
    return out


def _check_form(value: Any, name: str) -> Any:
    """Check the form of a constraint field before the sizes are known."""
    if value is None or isinstance(value, Polytope):
        return value
    if _is_staged(value):
        return _check_staged(value, name)
    if isinstance(value, (tuple, list)):
        if len(value) != 2:
            raise InvalidParameterError(
                f"Constraints.{name} must be a pair (lo, hi), a scalar c or an array c (meaning -c..c), "
                f"a Box or a Polytope; got a {type(value).__name__} of length {len(value)}."
            )
        arrays = [np.asarray(v) for v in value if v is not None and np.ndim(v) >= 1]
        if len(arrays) == 2 and arrays[0].size != arrays[1].size:
            raise DimensionError(
                f"Constraints.{name} has lo of length {arrays[0].size} and hi of length {arrays[1].size}; "
                "they must have the same length (a scalar broadcasts to any length).")
        sizes = [np.size(v) for v in value if v is not None]
        size = max(sizes) if sizes else 1
        try:
            as_bounds(value, f"Constraints.{name}", size=size)
        except DimensionError:
            pass  # lo and hi of different lengths that broadcast later (a scalar and a vector)
        return tuple(value)
    if isinstance(value, (int, float, np.integer, np.floating, np.ndarray)):
        as_bounds(value, f"Constraints.{name}", size=int(np.size(value)))
        return value
    raise InvalidParameterError(
        f"Constraints.{name} must be a pair (lo, hi), a scalar c or an array c (meaning -c..c), a Box "
        f"or a Polytope; got {describe(value)}."
    )


@dataclass(frozen=True, slots=True)
class SoftSpec:
    """One softened field: penalty ``rho`` on ``eps^2`` and the relaxation vectors."""

    rho: float
    v_min: Any
    v_max: Any


def _check_soft(soft: Any) -> dict[str, SoftSpec]:
    if soft is None:
        return {}
    if not isinstance(soft, Mapping):
        raise InvalidParameterError(
            f"Constraints.soft must be a mapping such as {{'y': 1e5}}; got {describe(soft)}."
        )
    out: dict[str, SoftSpec] = {}
    for key, spec in soft.items():
        if key not in _SOFTABLE:
            raise InvalidParameterError(
                f"Constraints.soft keys must be among {_SOFTABLE}; got {key!r}."
            )
        if isinstance(spec, Mapping):
            extra = set(spec) - {"rho", "v_min", "v_max"}
            if extra or "rho" not in spec:
                raise InvalidParameterError(
                    f"Constraints.soft[{key!r}] as a mapping needs 'rho' and optionally 'v_min', 'v_max'; "
                    f"got keys {sorted(spec)}."
                )
            rho, v_min, v_max = spec["rho"], spec.get("v_min", 1.0), spec.get("v_max", 1.0)
        else:
            rho, v_min, v_max = spec, 1.0, 1.0
        rho = as_float(rho, f"soft[{key!r}] rho", owner="Constraints", minimum=0.0, strict=True)
        for side, vec in (("v_min", v_min), ("v_max", v_max)):
            arr = as_vector(vec, f"Constraints.soft[{key!r}] {side}", broadcast=True,
                            size=int(np.size(vec)))
            if (arr < 0).any():
                raise InvalidParameterError(
                    f"Constraints.soft[{key!r}] {side} entries must be >= 0; got {describe(arr)}."
                )
        out[key] = SoftSpec(rho, v_min, v_max)
    rhos = {spec.rho for spec in out.values()}
    if len(rhos) > 1:
        raise InvalidParameterError(
            "Constraints.soft uses one slack for every softened field, so its rho values must agree; "
            f"got {dict((k, s.rho) for k, s in out.items())}."
        )
    return out


def _check_terminal(value: Any) -> Polytope | str | None:
    if value is None or isinstance(value, Polytope) or value == "mpi":
        return value
    if isinstance(value, (tuple, list)) and len(value) == 2:
        return Polytope(value[0], value[1])
    raise InvalidParameterError(
        f"Constraints.terminal_set must be a Polytope, a pair (A, b) or 'mpi'; got {describe(value)}."
    )


class Constraints(Frozen):
    """Constraints of the linear MPC problem (sizes are checked against the model later).

    Parameters
    ----------
    u, du, y, x : optional
        Each a pair ``(lo, hi)`` (scalars broadcast; ``None`` or infinities for unbounded sides),
        a scalar or array ``c`` meaning ``(-c, c)``, a ``Box`` (bounds) or a ``Polytope``
        (``G z <= g``). ``u`` and ``du`` hold for k = 0..N-1; ``y`` and ``x`` for k = 1..N.
        Per-stage bounds: ``lo`` and/or ``hi`` (or ``c``) of shape (N, n), row i for stage
        k = i (``u``, ``du``) or k = i + 1 (``y``, ``x``); only LinearMPC takes them.
    e : optional
        Tracking-error bounds ``lo <= y_k - r_k <= hi`` (k = 1..N; r_k the reference the solve is
        given), in the forms of ``y`` except a Polytope; per stage and ``stages`` as for ``y``. Only
        LinearMPC takes it; ``constraint_specs`` does not list it (it depends on the reference).
    stages : mapping, optional
        ``{"x": [1]}`` restricts a field to the listed stages, in its own convention (k = 0..N-1
        for ``u``, ``du``; k = 1..N for ``y``, ``x``); other stages are left unconstrained. Only
        LinearMPC takes it. Stages of ``u`` at or beyond the control horizon constrain the held
        move u_{Nu-1}.
    soft : mapping, optional
        ``{"y": rho}`` softens the output constraints with one slack ``eps >= 0`` and adds
        ``rho * eps^2``; ``{"y": {"rho": rho, "v_min": Vmin, "v_max": Vmax}}`` relaxes the bounds to
        ``y_min - eps*Vmin <= y <= y_max + eps*Vmax`` (0 keeps a side hard). ``"x"`` works the same.
        Polytope rows of a softened field are relaxed by ``eps``.
    terminal_set : Polytope, (A, b) or "mpi", optional
        ``x_N`` must lie in this set. ``"mpi"``: the maximal positively invariant set of the LQR
        closed loop (the LQR of the MPC's own weights) inside the state, output and input
        constraints, computed by the controller at construction.
    """

    __slots__ = ("_u", "_du", "_y", "_x", "_soft", "_terminal_set", "_stages", "_e")
    _u: Any
    _du: Any
    _y: Any
    _x: Any
    _soft: dict[str, SoftSpec]
    _terminal_set: Polytope | str | None
    _stages: dict[str, tuple[int, ...]]
    _e: Any
    _immutable = "Constraints is immutable; use constraints.replace(...)."

    def __init__(
        self,
        u: Any = None,
        du: Any = None,
        y: Any = None,
        x: Any = None,
        soft: Any = None,
        terminal_set: Any = None,
        stages: Any = None,
        e: Any = None,
    ) -> None:
        for name, value in zip(_FIELDS, (u, du, y, x)):
            object.__setattr__(self, f"_{name}", _check_form(value, name))
        object.__setattr__(self, "_soft", _check_soft(soft))
        object.__setattr__(self, "_terminal_set", _check_terminal(terminal_set))
        if isinstance(e, Polytope) and not isinstance(e, Box):
            raise InvalidParameterError(
                "Constraints.e (tracking-error bounds) must be a pair (lo, hi), a scalar or array c or a Box; "
                "got a Polytope.")
        object.__setattr__(self, "_e", _check_form(e, "e"))
        object.__setattr__(self, "_stages", _check_stages(stages))
        for key in self._stages:
            if getattr(self, f"_{key}") is None:
                raise InvalidParameterError(
                    f"Constraints.stages restricts {key!r}, but no {key!r} constraint is given.")
        for key in self._soft:
            if getattr(self, f"_{key}") is None:
                raise InvalidParameterError(
                    f"Constraints.soft softens {key!r}, but no {key!r} constraint is given."
                )

    u = property(lambda self: self._u, doc="Input constraint as given.")
    du = property(lambda self: self._du, doc="Input-increment constraint as given.")
    y = property(lambda self: self._y, doc="Output constraint as given.")
    x = property(lambda self: self._x, doc="State constraint as given.")
    e = property(lambda self: self._e, doc="Tracking-error constraint as given.")
    soft = property(lambda self: dict(self._soft), doc="Softened fields: name -> SoftSpec.")
    terminal_set = property(lambda self: self._terminal_set, doc="Terminal set, or None.")
    stages = property(lambda self: dict(self._stages), doc="Stage-restricted fields: name -> stage indices.")

    @property
    def staged(self) -> tuple[str, ...]:
        """The fields that vary over the stages (per-stage bounds or a ``stages`` restriction)."""
        return tuple(n for n in _FIRST_STAGE if n in self._stages or _is_staged(getattr(self, f"_{n}")))

    def resolve(self, sizes: Mapping[str, int], owner: str, horizon: int | None = None) -> ResolvedConstraints:
        """Resolve every field against the sizes ``{"u": nu, "du": nu, "y": ny, "x": nx}``.

        ``horizon`` (N) is given by the controllers that take per-stage constraints; without it they are
        refused.
        """
        staged = self.staged
        if staged and horizon is None:
            raise InvalidParameterError(
                f"{owner} does not take per-stage constraints; got Constraints with {', '.join(staged)} varying "
                "over the stages ((N, n) bounds or Constraints.stages). Give (n,) bounds for every stage, "
                "or use LinearMPC.")
        if self._e is not None and horizon is None:
            raise InvalidParameterError(
                f"{owner} does not take tracking-error constraints (Constraints.e); use LinearMPC or bound y.")
        bounds: dict[str, tuple[FloatArray, FloatArray]] = {}
        polytopes: dict[str, Polytope] = {}
        tracking: tuple[FloatArray, FloatArray] | None = None
        stage_bounds: dict[str, tuple[FloatArray, FloatArray]] = {}
        active: dict[str, NDArray[np.bool_]] = {}
        for name in _FIELDS + ("e",):
            value, size = getattr(self, f"_{name}"), sizes.get(name, sizes["y"])
            label = {"u": "nu", "du": "nu", "y": "ny", "x": "nx", "e": "ny"}[name]
            lo, hi = np.full(size, -np.inf), np.full(size, np.inf)
            if name in staged:
                assert horizon is not None
                active[name] = self._active(name, horizon, owner)
            if _is_staged(value):
                assert horizon is not None
                rows = _stage_rows(value)
                shape = next(np.shape(v) for v in (value if isinstance(value, tuple) else (value,))
                             if v is not None and np.ndim(v) == 2)
                if shape != (horizon, size):
                    raise DimensionError(
                        f"Constraints.{name} has per-stage bounds of shape {shape}, but {owner} needs "
                        f"(N, {label}) = ({horizon}, {size}) (or ({size},) for every stage).")
                pairs = [as_bounds(row, f"Constraints.{name} (row {k})", size=size, label=label)
                         for k, row in enumerate(rows)]
                lo2, hi2 = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
            elif isinstance(value, Box):
                if value.dim != size:
                    raise DimensionError(
                        f"Constraints.{name} is a Box of dimension {value.dim} but {owner} has {label}={size}."
                    )
                lo, hi = np.array(value.lo), np.array(value.hi)
            elif isinstance(value, Polytope):
                if value.dim != size:
                    raise DimensionError(
                        f"Constraints.{name} is a Polytope of dimension {value.dim} but {owner} has "
                        f"{label}={size}."
                    )
                polytopes[name] = value
            elif value is not None:
                lo, hi = as_bounds(value, f"Constraints.{name}", size=size, label=label)
            if name == "e" and value is None:
                continue
            if (name in staged or name == "e") and name not in polytopes:  # e is always held per stage
                assert horizon is not None
                if not _is_staged(value):
                    lo2, hi2 = np.tile(lo, (horizon, 1)), np.tile(hi, (horizon, 1))
                if name in active:
                    lo2[~active[name]], hi2[~active[name]] = -np.inf, np.inf
                if name == "e":
                    tracking = (lo2, hi2)
                    continue
                stage_bounds[name] = (lo2, hi2)
                lo, hi = lo2.min(axis=0), hi2.max(axis=0)  # the loosest over the stages
            bounds[name] = (lo, hi)
        soft: dict[str, tuple[FloatArray, FloatArray]] = {}
        rho = 0.0
        for key, spec in self._soft.items():
            size = sizes[key]
            label = "ny" if key == "y" else "nx"
            v_min = as_vector(spec.v_min, f"Constraints.soft[{key!r}] v_min", size=size, label=label)
            v_max = as_vector(spec.v_max, f"Constraints.soft[{key!r}] v_max", size=size, label=label)
            soft[key] = (v_min, v_max)
            rho = spec.rho
        terminal = self._terminal_set if isinstance(self._terminal_set, Polytope) else None
        if terminal is not None and terminal.dim != sizes["x"]:
            raise DimensionError(
                f"Constraints.terminal_set has dimension {terminal.dim} but {owner} has nx={sizes['x']}."
            )
        lo_du, hi_du = stage_bounds.get("du", bounds["du"])
        if (lo_du > 0).any() or (hi_du < 0).any():
            raise InvalidParameterError(
                "Constraints.du must allow du = 0 (lo <= 0 <= hi): moves are held after the control "
                f"horizon; got lo={lo_du.tolist()}, hi={hi_du.tolist()}."
            )
        return ResolvedConstraints(bounds, polytopes, soft, rho, terminal, stage_bounds,
                                   {n: m for n, m in active.items() if n in polytopes}, tracking)

    def _active(self, name: str, horizon: int, owner: str) -> NDArray[np.bool_]:
        """Rows (stages) of ``name`` that are constrained: all, or those of ``stages``."""
        mask = np.ones(horizon, dtype=bool)
        if name in self._stages:
            first = _FIRST_STAGE[name]
            idx = np.array(self._stages[name]) - first
            if idx.max() >= horizon:
                raise InvalidParameterError(
                    f"Constraints.stages[{name!r}] indices must be at most {horizon - 1 + first} for {owner}'s "
                    f"horizon N={horizon}; got {list(self._stages[name])}.")
            mask[:] = False
            mask[idx] = True
        return mask

    def __repr__(self) -> str:
        given = [name for name in _FIELDS + ("e",) if getattr(self, f"_{name}") is not None]
        extra = (["soft=" + ",".join(self._soft)] if self._soft else []) + (
            ["terminal_set"] if self._terminal_set is not None else []) + (
            ["stages=" + ",".join(self._stages)] if self._stages else [])
        return f"Constraints({', '.join(given + extra) or 'none'})"


@dataclass(frozen=True, slots=True)
class ResolvedConstraints:
    """Constraints at a model's sizes: bounds per field, polytopes, soft vectors and rho.

    ``stage_bounds`` holds the (N, n) bounds of the fields that vary over the stages (infinite at the
    stages they leave free; ``bounds`` then holds the loosest over the stages); ``polytope_stages``
    the constrained stages (a boolean row mask, N entries) of stage-restricted polytopes.
    """

    bounds: dict[str, tuple[FloatArray, FloatArray]]
    polytopes: dict[str, Polytope]
    soft: dict[str, tuple[FloatArray, FloatArray]]
    rho: float
    terminal_set: Polytope | None
    stage_bounds: dict[str, tuple[FloatArray, FloatArray]] = field(default_factory=dict)
    polytope_stages: dict[str, NDArray[np.bool_]] = field(default_factory=dict)
    tracking: tuple[FloatArray, FloatArray] | None = None  # (N, ny) bounds on y_k - r_k, k = 1..N

    @property
    def staged(self) -> bool:
        """Whether some field varies over the stages."""
        return bool(self.stage_bounds or self.polytope_stages)
