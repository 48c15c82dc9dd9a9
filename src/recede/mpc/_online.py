"""Per-call changes of a linear MPC design: weights and bounds for one solve, without a new transcription.

``Online`` belongs to one controller. ``call(weights, bounds)`` checks a call's options against the design's
structure and returns a ``CallOptions``: the backend to solve with (the design's, or one whose Hessian was
refactored for these weights, kept for the next call with the same weights), the cost data (for the reported
cost) and the bound vectors. ``per_solve`` adds the bounds that change at every solve (the contraction
constraint, whose right-hand side is ``alpha ||M x_0||_inf``).

What may change without a rebuild is what leaves the QP's variables, rows and parameter layout alone:
- weights: the cost terms of the transcription weighed anew (``quadratic_cost``); a term absent at design may
  be added unless it needs a parameter block theta does not have (``y`` needs ``r``, ``du`` needs ``u_prev``),
  and the weights that define the prediction or the rows (the LQR tail gain, an ``"mpi"`` terminal set) stay;
- bounds: every bound that has a row or a simple bound in the QP (``BoundSources``): changed, or removed with
  an infinite value; a finite bound where the design has none is refused. The terminal set's rows can be
  switched off.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._validate import describe
from ..errors import DimensionError, InvalidParameterError, SolverError
from ..qp import OnlineBackend, QPBounds, make_backend
from ._design import LinearDesign, last_stage
from ._formulation import BOUND_FIELDS, CostData, quadratic_cost
from ._weights import Weights, lqr_terminal_weight

FloatArray = NDArray[np.float64]

__all__ = ["CallOptions", "Online"]

_FIRST_STAGE = {"u": 0, "du": 0, "y": 1, "x": 1, "e": 1}
_LABEL = {"u": "nu", "du": "nu", "y": "ny", "x": "nx", "e": "ny"}


class CallOptions(NamedTuple):
    """One call's options, checked: the backend (None: the design's), its cost data (None: the design's) and
    the bound vectors (None: the design's)."""

    backend: OnlineBackend | None
    cost: CostData | None
    bounds: QPBounds | None


class Online:
    """The per-call machinery of one controller (see the module docstring)."""

    __slots__ = ("design", "solver", "options", "owner", "_uncovered", "_partly_covered", "_rows_of", "_sizes",
                 "_design_key", "_last_given", "_last_key", "_backend", "_backend_key", "_cost", "_contraction")

    def __init__(self, design: LinearDesign, solver: str, options: Mapping[str, Any] | None, owner: str) -> None:
        self.design, self.solver, self.options, self.owner = design, solver, options, owner
        src = design.sources
        covered = src.implied.copy()
        for index in (src.src_lo, src.src_hi, src.lb_from.reshape(-1), src.ub_from.reshape(-1)):
            covered[index] = True
        self._uncovered = ~covered
        self._partly_covered = {name for name, (start, n) in src.fields.items()
                                if self._uncovered[start: start + 2 * src.horizon * n].any()}
        # per field, the rows its bounds reach: (rows_lo, src_lo, off_lo, rows_hi, src_hi, off_hi)
        self._rows_of = {}
        for name, (start, n) in src.fields.items():
            inside = slice(start, start + 2 * src.horizon * n)
            lo = (src.src_lo >= inside.start) & (src.src_lo < inside.stop)
            hi = (src.src_hi >= inside.start) & (src.src_hi < inside.stop)
            self._rows_of[name] = (src.rows_lo[lo], src.src_lo[lo], src.off_lo[lo], src.rows_hi[hi], src.src_hi[hi],
                                   src.off_hi[hi])
        model = design.model
        self._sizes = {"u": model.nu, "du": model.nu, "y": model.ny, "x": model.nx, "e": model.ny}
        p = design.base.problem
        self._design_key = _key((p.Qy, p.Qx, p.Ru, p.Rdu, p.P))
        self._last_given: Any = None  # the Weights of the last call with weights, and their key
        self._last_key: bytes | None = None
        self._backend: OnlineBackend | None = None  # refactored for the weights of _backend_key, with their cost
        self._backend_key: bytes | None = None
        self._cost: CostData | None = None
        self._contraction = None
        if p.contraction is not None and src.contraction is not None:
            alpha, M = p.contraction
            nx = p.A.shape[0]
            self._contraction = (alpha, M @ design.expressions["X"].T[:nx], src.contraction)

    @property
    def contraction_factor(self) -> float:
        """alpha of the contraction constraint (NaN without one)."""
        return float("nan") if self._contraction is None else float(self._contraction[0])

    # -- one call's options --------------------------------------------------------------------------------
    def call(self, weights: Any, bounds: Any, method: str) -> CallOptions:
        """``weights`` and ``bounds`` of one call (either may be None), checked; raises a RecedeError naming
        ``method`` (``"solve"`` or ``"__call__"``) for bad ones."""
        backend, cost = (None, None) if weights is None else self._weights(weights, f"{self.owner}.{method}")
        return CallOptions(backend, cost, None if bounds is None else self._bounds(bounds, f"{self.owner}.{method}"))

    def per_solve(self, bounds: QPBounds | None, theta: FloatArray) -> QPBounds | None:
        """``bounds`` (the design's when None) with the rows that change at every solve set for ``theta``: the
        contraction ``-alpha ||M x_0|| <= M x_1 <= alpha ||M x_0||`` (x_0 the prediction's first state)."""
        if self._contraction is None:
            return bounds
        alpha, Mx0, rows = self._contraction
        qp = self.design.qp
        lb, ub, wl, wu = (qp.lb, qp.ub, qp.wl, qp.wu) if bounds is None else bounds
        level = alpha * float(np.abs(Mx0 @ theta).max(initial=0.0))
        wl, wu = wl.copy(), wu.copy()
        wl[rows] = -level  # M x_1 has no constant part (x_1 = A x_0 + B u_0 + Bv v_0)
        wu[rows] = level
        return QPBounds(lb, ub, wl, wu)

    # -- weights -------------------------------------------------------------------------------------------
    def _weights(self, given: Any, where: str) -> tuple[OnlineBackend | None, CostData | None]:
        if given is self._last_given:  # the same (immutable) Weights as the last call's
            return (None, None) if self._last_key == self._design_key else (self._backend, self._cost)
        if isinstance(given, Mapping):
            given = Weights(**given)  # unknown names raise, with a suggestion
        if not isinstance(given, Weights):
            raise InvalidParameterError(
                f"weights of {where} must be a Weights (or a mapping of its terms: y, x, u, du, terminal) with the "
                f"terms to change for this call; got {describe(given)}.")
        Qy, Qx, Ru, Rdu, P = self._resolve(given)
        self._check_structure(Qy, Qx, Ru, Rdu, where)
        key = _key((Qy, Qx, Ru, Rdu, P))
        design = self.design
        if key != self._design_key and key != self._backend_key:  # refactor the online backend for these weights
            qp = design.qp
            cost = quadratic_cost(design.terms, {"y": Qy, "x": Qx, "u": Ru, "du": Rdu, "terminal": P,
                                                 "slack": np.array([[design.resolved.rho]])},
                                  qp.n_variables, qp.n_parameters, design.formulation == "sparse")
            try:
                if self._backend is None:
                    backend: Any = make_backend(dataclasses.replace(qp, H=cost.H, F=cost.F, f0=cost.f0),
                                                self.solver, self.options, owner=self.owner)
                else:
                    backend = self._backend
                    backend.set_cost(cost.H, cost.F, cost.f0)
            except SolverError as exc:
                self._backend = self._cost = self._backend_key = self._last_given = self._last_key = None
                raise InvalidParameterError(
                    f"weights of {where}: the QP with these weights cannot be solved ({exc}) Keep a positive "
                    "definite input or input-increment weight.") from None
            self._backend, self._cost, self._backend_key = backend, cost, key
        self._last_given, self._last_key = given, key
        return (None, None) if key == self._design_key else (self._backend, self._cost)

    def _resolve(self, given: Weights) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """The design's resolved weights with the terms of ``given`` in their place, ``terminal="lqr"`` resolved
        anew when the weights it depends on change (what ``resolve_weights`` gives for the merged Weights)."""
        design = self.design
        base, p = design.base, design.base.problem
        model = base.model
        new = given.resolve(model.nx, model.nu, model.ny, base.horizon, self.owner)
        Qy, Qx, Ru, Rdu = (p_w if getattr(given, name) is None else n_w
                           for name, p_w, n_w in zip(("y", "x", "u", "du"), (p.Qy, p.Qx, p.Ru, p.Rdu), new[:4]))
        terminal = given.terminal if given.terminal is not None else base.weights.terminal
        if not isinstance(terminal, str):
            return Qy, Qx, Ru, Rdu, p.P if given.terminal is None else np.asarray(new.P)
        if isinstance(base.weights.terminal, str) and all(
                W is old for W, old in ((Qy, p.Qy), (Qx, p.Qx), (Ru, p.Ru))):
            return Qy, Qx, Ru, Rdu, p.P  # "lqr" of the design's weights
        Qt = last_stage(Qx) + model.C.T @ last_stage(Qy) @ model.C
        return Qy, Qx, Ru, Rdu, lqr_terminal_weight(model.A, model.B, Qt, last_stage(Ru))

    def _check_structure(self, Qy: FloatArray, Qx: FloatArray, Ru: FloatArray, Rdu: FloatArray, where: str) -> None:
        """Refuse weights that would change the QP's variables, rows or parameter layout."""
        design = self.design
        p, lay = design.base.problem, design.layout
        if lay.r is None and np.any(Qy):
            raise InvalidParameterError(
                f"weights of {where}: Weights.y was absent at design, so the QP has no reference parameters r; "
                f"adding the output term changes the QP's parameter layout. Use ctrl.replace(weights=...), or "
                "design with a small output weight to change it per call.")
        if lay.u_prev is None and np.any(Rdu):
            raise InvalidParameterError(
                f"weights of {where}: Weights.du was absent at design (and du is not bounded), so the QP has no "
                "parameter u_prev; adding the input-increment term changes the QP's parameter layout. Use "
                "ctrl.replace(weights=...), or design with a small du weight to change it per call.")
        fixed = "tail='lqr' (its gain K is the LQR gain of these weights)" if p.tail_gain is not None else (
            "terminal_set='mpi' (the set is that of the LQR of these weights)"
            if isinstance(design.constraints.terminal_set, str) else None)
        if fixed is not None:
            for name, new, old in (("y", Qy, p.Qy), ("x", Qx, p.Qx), ("u", Ru, p.Ru)):
                if new.shape != old.shape or not np.array_equal(new, old):
                    raise InvalidParameterError(
                        f"weights of {where}: Weights.{name} defines the predictions or the rows of a design with "
                        f"{fixed}, so it cannot change without a new transcription. Use ctrl.replace(weights=...); "
                        "per call, Weights.du and a terminal matrix may change.")

    # -- bounds --------------------------------------------------------------------------------------------
    def _bounds(self, given: Any, where: str) -> QPBounds:
        design = self.design
        src = design.sources
        if not isinstance(given, Mapping):
            raise InvalidParameterError(
                f"bounds of {where} must be a mapping such as {{'u': (lo, hi)}} (keys among u, du, y, x, e, "
                f"terminal); got {describe(given)}.")
        beta = src.beta.copy()
        N = src.horizon
        terminal = True
        changed: list[str] = []
        for key, value in given.items():
            if key == "terminal":
                if not isinstance(value, (bool, np.bool_)):
                    raise InvalidParameterError(f"bounds['terminal'] of {where} must be True or False (keep or drop "
                                                f"the terminal set's rows); got {describe(value)}.")
                if src.terminal is None:
                    raise InvalidParameterError(f"bounds['terminal'] of {where}: the design has no terminal set.")
                terminal = bool(value)
                continue
            if key not in BOUND_FIELDS:
                close = difflib.get_close_matches(str(key), (*BOUND_FIELDS, "terminal"), n=1)
                hint = f" Did you mean {close[0]!r}?" if close else ""
                raise InvalidParameterError(
                    f"bounds of {where} has the key {key!r}; the keys are u, du, y, x, e and terminal.{hint}")
            size = self._sizes[key]
            lo, hi = _stage_pair(value, key, N, size, where)
            if key == "du" and not (np.all(lo <= 0) and np.all(hi >= 0)):
                lo, hi = np.broadcast_to(lo, (N, size)), np.broadcast_to(hi, (N, size))
                k, i = np.argwhere((lo > 0) | (hi < 0))[0]
                raise InvalidParameterError(
                    f"bounds['du'] of {where} must allow du = 0 (lo <= 0 <= hi; moves are held after the control "
                    f"horizon); got lo={lo[k, i]:g}, hi={hi[k, i]:g} at stage k={k}, entry {i}.")
            if key not in src.fields:  # e without tracking-error rows at design
                if np.isfinite(lo).any() or np.isfinite(hi).any():  # (scalars too)
                    raise InvalidParameterError(
                        f"bounds['e'] of {where}: the design has no tracking-error rows (Constraints.e); use "
                        "ctrl.replace(constraints=...), or design with large finite e bounds to change them per "
                        "call.")
                continue
            start, n = src.fields[key]
            part = beta[start: start + 2 * N * n]
            both = part.reshape(2, N, n)
            both[0], both[1] = lo, hi
            if key in self._partly_covered:
                missing = np.isfinite(part) & self._uncovered[start: start + 2 * N * n]
                if missing.any():
                    self._refuse(start + int(np.argmax(missing)), beta, where)
            changed.append(key)
        qp = design.qp
        lb, ub, wl, wu = qp.lb, qp.ub, qp.wl, qp.wu  # the design's, unless a change reaches them
        if any(self._rows_of[key][0].size or self._rows_of[key][3].size for key in changed) or not terminal:
            wl, wu = wl.copy(), wu.copy()
            for key in changed:
                rows_lo, src_lo, off_lo, rows_hi, src_hi, off_hi = self._rows_of[key]
                wl[rows_lo] = beta[src_lo] - off_lo
                wu[rows_hi] = beta[src_hi] - off_hi
            if not terminal and src.terminal is not None:
                wu[src.terminal] = np.inf
        if "u" in changed:  # the simple bounds are the free moves' (u's alone)
            lb, ub = lb.copy(), ub.copy()
            lb[src.lb_at] = beta[src.lb_from].max(axis=1)
            ub[src.ub_at] = beta[src.ub_from].min(axis=1)
        return QPBounds(lb, ub, wl, wu)

    def _refuse(self, index: int, beta: FloatArray, where: str) -> None:
        src = self.design.sources
        N = src.horizon
        for name, (start, n) in src.fields.items():
            if start <= index < start + 2 * N * n:
                offset = index - start
                side = "lower" if offset < N * n else "upper"
                row, entry = divmod(offset % (N * n), n)
                break
        else:  # pragma: no cover  (every entry of beta belongs to a field)
            raise AssertionError(index)
        raise InvalidParameterError(
            f"bounds['{name}'] of {where} has a finite {side} bound ({beta[index]:g}) at stage "
            f"k={row + _FIRST_STAGE[name]}, entry {entry}, where the design has none: the bound was infinite at "
            "design, so the QP has no row for it. Use ctrl.replace(constraints=...), or design with a large finite "
            "bound there to change it per call.")


def _key(weights: tuple[Any, ...]) -> bytes:
    """A key that is equal for equal resolved weights (shapes and values)."""
    return b"|".join(repr(np.shape(W)).encode() + np.ascontiguousarray(W, dtype=np.float64).tobytes()
                     for W in weights)


def _stage_pair(value: Any, key: str, N: int, n: int, where: str) -> tuple[Any, Any]:
    """``(lo, hi)`` from a pair (each side None, a scalar, (n,) or (N, n)) or a magnitude c (a scalar, (n,) or
    (N, n) array, meaning -c..c), checked; each is returned as given (broadcastable to (N, n))."""
    def side(raw: Any, name: str, fill: float) -> Any:
        if raw is None:
            return fill
        if type(raw) is float or type(raw) is int:  # the common case, without NumPy's overhead
            return float(raw)
        if type(raw) is np.ndarray and raw.dtype == np.float64:
            arr = raw
        else:
            try:
                arr = np.asarray(raw, dtype=np.float64)
            except (TypeError, ValueError):
                raise InvalidParameterError(f"bounds['{key}'] {name} of {where} must be numeric; got "
                                            f"{describe(raw)}.") from None
        if arr.ndim and arr.shape != (n,) and arr.shape != (N, n):
            raise DimensionError(f"bounds['{key}'] {name} of {where} must have shape ({_LABEL[key]},) = ({n},) or "
                                 f"(N, {_LABEL[key]}) = ({N}, {n}) (a scalar broadcasts); got shape {arr.shape}.")
        return arr

    if isinstance(value, (tuple, list)):
        if len(value) != 2:
            raise InvalidParameterError(
                f"bounds['{key}'] of {where} must be a pair (lo, hi) or a magnitude c (meaning -c..c); got a "
                f"{type(value).__name__} of length {len(value)}.")
        lo, hi = side(value[0], "lower bound", -np.inf), side(value[1], "upper bound", np.inf)
    else:
        c = side(value, "magnitude", np.inf)
        if not np.all(c >= 0):
            raise InvalidParameterError(f"bounds['{key}'] of {where} given as a magnitude c (meaning -c..c) must be "
                                        f">= 0; got {describe(value)}. Pass a pair (lo, hi) for asymmetric bounds.")
        lo, hi = -c, c
    # one test for all (NaN fails lo <= hi); the culprit is looked for only when it fails
    ok = (lo <= hi) & (lo < np.inf) & (hi > -np.inf)
    if ok if type(ok) is bool else ok.all():
        return lo, hi
    for name, arr in (("lower bound", lo), ("upper bound", hi)):
        if np.isnan(arr).any():
            k, i = np.argwhere(np.isnan(np.broadcast_to(arr, (N, n))))[0]
            raise InvalidParameterError(f"bounds['{key}'] {name} of {where} must not contain NaN; found one at "
                                        f"stage row {k}, entry {i}.")
    lo2, hi2 = np.broadcast_to(lo, (N, n)), np.broadcast_to(hi, (N, n))
    if (lo2 > hi2).any():
        k, i = np.argwhere(lo2 > hi2)[0]
        raise InvalidParameterError(f"bounds['{key}'] of {where} has lo > hi at stage row {k}, entry {i} "
                                    f"(lo={lo2[k, i]:g}, hi={hi2[k, i]:g}).")
    raise InvalidParameterError(f"bounds['{key}'] of {where} has a lower bound of +inf or an upper bound of "
                                "-inf, which no value satisfies.")
