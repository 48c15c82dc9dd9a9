"""What the predictive controllers share: design resolution and the per-step bookkeeping.

``resolve_design`` checks a model, horizons, weights and constraints and resolves them into the
``Problem`` of ``_formulation``; ``PredictiveController`` is the one small base class of LinearMPC and
LPMPC (sizes, bounds, ``replace``, the parameter vector theta, the failure policy, lazy predictions).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NoReturn, Self

import numpy as np
from numpy.typing import NDArray

from .._validate import (as_choice, as_int, as_vector, as_weight, checked_keywords, describe,
                         reject_unknown_keywords)
from ..control import dare
from ..errors import DimensionError, InvalidParameterError, RecedeWarning
from ..qp import Status
from ..sets import Polytope
from ..systems import LinearSystem
from ._constraints import Constraints, ResolvedConstraints
from ._formulation import Expression, ParameterLayout, Problem
from ._solution import Solution
from ._terminal import mpi_terminal_set
from ._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["Design", "resolve_design", "PredictiveController", "reject_keywords", "rebuild_controller"]


@dataclass(frozen=True, eq=False)
class Design:
    """A controller design resolved to the model's sizes (the arguments, checked)."""

    __slots__ = ("model", "horizon", "control_horizon", "weights", "constraints", "on_failure", "input_delay",
                 "problem")
    model: LinearSystem
    horizon: int
    control_horizon: int
    weights: Weights
    constraints: Constraints
    on_failure: str
    input_delay: int
    problem: Problem


def resolve_design(owner: str, model: Any, horizon: Any, control_horizon: Any, weights: Any, constraints: Any,
                   on_failure: Any, input_delay: Any, u_ref: Any, x_ref: Any, *,
                   lqr_terminal: bool = True) -> Design:
    """Check every design argument and resolve weights, constraints and terminal ingredients."""
    if not isinstance(model, LinearSystem):
        raise InvalidParameterError(
            f"The 'model' parameter of {owner} must be a LinearSystem; got {describe(model)}.")
    if np.any(model.D != 0):
        raise InvalidParameterError(
            f"The 'model' of {owner} must have no direct feedthrough (D = 0); got max |D| = "
            f"{float(np.abs(model.D).max()):g}. Add a state or a delay so that u acts through B."
        )
    N = as_int(horizon, "horizon", owner=owner, minimum=1)
    Nu = N if control_horizon is None else as_int(control_horizon, "control_horizon", owner=owner,
                                                  minimum=1, maximum=N)
    weights = Weights() if weights is None else weights
    constraints = Constraints() if constraints is None else constraints
    if not isinstance(weights, Weights):
        raise InvalidParameterError(
            f"The 'weights' parameter of {owner} must be a Weights; got {describe(weights)}.")
    if not isinstance(constraints, Constraints):
        raise InvalidParameterError(
            f"The 'constraints' parameter of {owner} must be a Constraints; got {describe(constraints)}.")
    as_choice(on_failure, "on_failure", owner=owner, choices=("raise", "fallback"))
    delay = as_int(input_delay, "input_delay", owner=owner, minimum=0)
    nx, nu, ny = model.nx, model.nu, model.ny

    def weight(value: Any, name: str, size: int, label: str) -> FloatArray:
        if value is None:
            return np.zeros((size, size))
        return as_weight(value, f"Weights.{name}", size=size, label=label)

    Qy, Qx = weight(weights.y, "y", ny, "ny"), weight(weights.x, "x", nx, "nx")
    Ru, Rdu = weight(weights.u, "u", nu, "nu"), weight(weights.du, "du", nu, "nu")
    Qt = Qx + model.C.T @ Qy @ model.C
    if isinstance(weights.terminal, str):  # "lqr"
        if not lqr_terminal:
            raise InvalidParameterError(
                f"Weights.terminal='lqr' is a quadratic construction and has no meaning in {owner}; "
                "pass a matrix P (used inside the norm, ||P (x_N - x_ref)||) or use LinearMPC.")
        if np.linalg.eigvalsh(Ru).min() <= 1e-12 * max(1.0, float(np.abs(Ru).max())):
            raise InvalidParameterError(
                "Weights.terminal='lqr' needs Weights.u (Ru) symmetric positive definite; "
                f"got min eigenvalue {np.linalg.eigvalsh(Ru).min():.3g}."
            )
        P = dare(model.A, model.B, Qt, Ru) - Qt
        P = 0.5 * (P + P.T)
    else:
        P = weight(weights.terminal, "terminal", nx, "nx")
    u_ref_ = np.zeros(nu) if u_ref is None else as_vector(u_ref, "u_ref", owner=owner, size=nu, label="nu")
    x_ref_ = np.zeros(nx) if x_ref is None else as_vector(x_ref, "x_ref", owner=owner, size=nx, label="nx")
    resolved = constraints.resolve({"u": nu, "du": nu, "y": ny, "x": nx}, owner)
    if isinstance(constraints.terminal_set, str):  # "mpi"
        if Nu < N:
            warnings.warn("terminal_set='mpi' with control_horizon < horizon: the shifted plan is not "
                          "in the blocked move set, so recursive feasibility is not guaranteed.",
                          RecedeWarning, stacklevel=4)
        terminal_set, _ = mpi_terminal_set(model.A, model.B, model.C, Qt, Ru, resolved)
        resolved = dataclasses.replace(resolved, terminal_set=terminal_set)
    problem = Problem(model.A, model.B, model.C, model.Bv, model.Dv, N, Nu, delay, Qy, Qx, Ru, Rdu, P,
                      u_ref_, x_ref_, resolved)
    return Design(model, N, Nu, weights, constraints, on_failure, delay, problem)


class _Memory:
    """Mutable solver-side state: the last optimal plan, for the fallback policy."""

    __slots__ = ("plan", "age")

    def __init__(self) -> None:
        self.plan: FloatArray | None = None  # (N, nu) inputs of the last OPTIMAL solve
        self.age = 0  # solves since that plan was made


class PredictiveController:
    """Base of the MPC controllers: a resolved design, its transcription's expressions, solver memory.

    A subclass calls ``_settle`` once at the end of ``__init__`` and adds ``solve`` and ``__call__``.
    """

    __slots__ = ("_args", "model", "horizon", "control_horizon", "weights", "constraints", "on_failure",
                 "input_delay", "u_ref", "x_ref", "Qy", "Qx", "Ru", "Rdu", "P", "layout", "_resolved", "_expr",
                 "_u_index", "_memory", "_nth_x")
    _args: dict[str, Any]
    model: LinearSystem
    horizon: int
    control_horizon: int
    weights: Weights
    constraints: Constraints
    on_failure: str
    input_delay: int
    u_ref: FloatArray
    x_ref: FloatArray
    Qy: FloatArray
    Qx: FloatArray
    Ru: FloatArray
    Rdu: FloatArray
    P: FloatArray
    layout: ParameterLayout
    _resolved: ResolvedConstraints
    _expr: dict[str, Expression]
    _u_index: NDArray[np.intp]
    _memory: _Memory
    _nth_x: int

    def _settle(self, args: dict[str, Any], design: Design, layout: ParameterLayout,
                expr: dict[str, Expression], **extra: Any) -> None:
        """Store the design and the subclass's own fields (arrays made read-only)."""
        p = design.problem
        fields = dict(_args=args, model=design.model, horizon=design.horizon,
                      control_horizon=design.control_horizon, weights=design.weights,
                      constraints=design.constraints, on_failure=design.on_failure,
                      input_delay=design.input_delay, u_ref=p.u_ref, x_ref=p.x_ref, Qy=p.Qy, Qx=p.Qx, Ru=p.Ru,
                      Rdu=p.Rdu, P=p.P, layout=layout, _resolved=p.constraints, _expr=expr,
                      _u_index=_u_index(expr["U"], design.horizon, design.model.nu), _memory=_Memory(),
                      _nth_x=layout.x.stop, **extra)
        for name, value in fields.items():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; use ctrl.replace(...) for a changed design.")

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the constructor arguments: unpickling rebuilds a fresh controller (no solver state)."""
        return rebuild_controller, (type(self), self._args)

    # -- sizes and views -------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        """Length of the state ``solve`` expects (model.nx + input_delay * nu)."""
        return int(self._nth_x)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self.model.nu)

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(self.model.ny)

    @property
    def nv(self) -> int:
        """Number of measured disturbances."""
        return int(self.model.nv)

    @property
    def dt(self) -> float:
        """Sample time in seconds."""
        return float(self.model.dt)

    @property
    def terminal_set(self) -> Polytope | None:
        """The terminal set in force (computed for ``terminal_set="mpi"``), or None."""
        return self._resolved.terminal_set

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Resolved bounds ``{"u", "du", "y", "x"} -> (lo, hi)`` (infinite where absent)."""
        return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self._resolved.bounds.items()}

    def replace(self, **changes: Any) -> Self:
        """A new controller with some constructor arguments changed (fresh solver state)."""
        args = {**self._args, **changes}  # an unknown name raises UnknownParameterError in __init__
        return type(self)(**args)

    # -- per-step path ---------------------------------------------------------------------------
    @checked_keywords
    def parameters(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None) -> FloatArray:
        """The parameter vector theta of the QP for this call (see ``layout``).

        Parameters
        ----------
        x, r, u_prev, v : array_like
            As in :meth:`solve`.

        Returns
        -------
        ndarray, shape (layout.size,)
            ``[x, r_1..r_N, u_prev, v_0..v_{d+N}]``, the blocks the problem uses.
        """
        return self._theta(x, r, u_prev, v)

    def _theta(self, x: Any, r: Any, u_prev: Any, v: Any) -> FloatArray:
        lay = self.layout
        n_x = self._nth_x
        theta = np.empty(lay.size)  # fresh per call: a Solution keeps it for its lazy X and Y
        xa = np.asarray(x, dtype=np.float64)
        if xa.shape != (n_x,):
            raise DimensionError(f"x of {type(self).__name__}.solve must have shape ({n_x},); got {np.shape(x)}"
                                 + (" (the state of model.with_input_delay(d))." if self.input_delay else "."))
        theta[:n_x] = xa
        model = self.model
        if lay.r is not None:
            ny = model.ny
            _fill_preview(theta[lay.r].reshape(self.horizon, ny), r, "r", ny, "ny", type(self).__name__)
        elif r is not None:
            raise InvalidParameterError(
                f"r was given to {type(self).__name__}.solve, but the controller has no output weight "
                "(Weights(y=...)), so a reference would have no effect."
            )
        if u_prev is not None:  # checked even when no term uses it: a wrong size is a caller's mistake
            up = np.asarray(u_prev, dtype=np.float64)
            if up.shape != (model.nu,):
                raise DimensionError(f"u_prev of {type(self).__name__}.solve must have shape ({model.nu},); "
                                     f"got {up.shape}.")
        if lay.u_prev is not None:
            if u_prev is None:
                theta[lay.u_prev] = xa[-model.nu:] if self.input_delay else 0.0
            else:
                theta[lay.u_prev] = up
        if lay.v is not None:
            nv = model.nv
            _fill_preview(theta[lay.v].reshape(-1, nv), v, "v", nv, "nv", type(self).__name__)
        elif v is not None:
            raise InvalidParameterError(f"v was given to {type(self).__name__}.solve, but the model has no measured "
                                        "disturbance (nv = 0).")
        # one cheap check for NaN/inf anywhere; the slow search for the culprit runs only on failure
        if np.count_nonzero(np.isfinite(theta)) != theta.shape[0]:
            for name, value in (("x", x), ("r", r), ("u_prev", u_prev), ("v", v)):
                if value is not None and not np.isfinite(np.asarray(value, dtype=np.float64)).all():
                    raise InvalidParameterError(f"{name} of {type(self).__name__}.solve must be finite; got "
                                                f"{describe(np.asarray(value))}.")
        return theta

    def _failed(self, theta: FloatArray, u_prev: Any, status: Status, iterations: int, solve_time: float,
                message: str) -> Solution:
        N, nu = self.horizon, self.model.nu
        nan_plan = np.full((N, nu), np.nan)
        nan_plan.flags.writeable = False
        if self.on_failure == "raise":
            return Solution(np.full(nu, np.nan), nan_plan, float("nan"), status, iterations, solve_time, (),
                            float("nan"), message, None, _Predictor(self, None, theta))
        memory = self._memory
        memory.age += 1
        if memory.plan is not None:
            shift = min(memory.age, N - 1)
            U = np.vstack([memory.plan[shift:], np.repeat(memory.plan[-1:], shift, axis=0)])
            note = f"{message}; applied move {memory.age} of the plan made {memory.age} step(s) ago"
        else:
            lo, hi = self._resolved.bounds["u"]
            if self.layout.u_prev is not None:
                u_prev = theta[self.layout.u_prev]
            else:
                u_prev = np.zeros(nu) if u_prev is None else np.asarray(u_prev, dtype=np.float64).reshape(nu)
            du_lo, du_hi = self._resolved.bounds["du"]
            hold = np.clip(np.clip(u_prev, u_prev + du_lo, u_prev + du_hi), lo, hi)
            U = np.repeat(hold[None, :], N, axis=0)
            note = f"{message}; no earlier plan, so held u_prev projected onto the input bounds"
        U.flags.writeable = False
        return Solution(U[0].copy(), U, float("nan"), Status.FALLBACK, iterations, solve_time, (), float("nan"),
                        note, status, _Predictor(self, None, theta, U))


def rebuild_controller(cls: type, args: Mapping[str, Any]) -> Any:
    """Construct ``cls(**args)``: how every controller is unpickled (controllers travel as their arguments)."""
    return cls(**args)


class _Predictor:
    """Computes a Solution's predicted X and Y on first access."""

    __slots__ = ("ctrl", "z", "theta", "U", "cache")

    def __init__(self, ctrl: PredictiveController, z: FloatArray | None, theta: FloatArray,
                 U: FloatArray | None = None) -> None:
        self.ctrl, self.z, self.theta, self.U = ctrl, z, theta, U
        self.cache: dict[str, FloatArray] = {}

    def __call__(self, what: str) -> FloatArray:
        if what not in self.cache:
            value = self._compute(what)
            value.flags.writeable = False
            self.cache[what] = value
        return self.cache[what]

    def _compute(self, what: str) -> FloatArray:
        ctrl = self.ctrl
        model, N = ctrl.model, ctrl.horizon
        size = model.nx if what == "X" else model.ny
        if self.z is not None:
            return ctrl._expr[what].evaluate(self.z, self.theta).reshape(N + 1, size)
        if self.U is None:
            return np.full((N + 1, size), np.nan)
        # fallback plan: roll the model forward from x_0 of the prediction
        x = ctrl._expr["X"].T[: model.nx] @ self.theta
        v_rows = self.theta[ctrl.layout.v].reshape(-1, model.nv) if ctrl.layout.v is not None else None
        d = ctrl.input_delay
        X, Y = [x], []
        for k in range(N + 1):
            vk = v_rows[d + k] if v_rows is not None else None
            Y.append(model.output(X[k], v=vk))
            if k < N:
                X.append(model.step(X[k], self.U[k], v=vk))
        return np.asarray(X if what == "X" else Y)


def reject_keywords(owner: str, unknown: Mapping[str, Any]) -> NoReturn:
    """Raise the same error ``checked_keywords`` would, for the per-step methods' ``**unknown``."""
    reject_unknown_keywords(owner, unknown, ("x", "r", "u_prev", "v"))


def _u_index(U: Any, N: int, nu: int) -> NDArray[np.intp]:
    """Indices into z of the planned inputs u_0..u_{N-1} (each row of U's S picks one entry of z)."""
    S = U.S.toarray() if hasattr(U.S, "toarray") else np.asarray(U.S)
    return np.argmax(S, axis=1).reshape(N, nu)


def _fill_preview(block: FloatArray, value: Any, name: str, size: int, label: str, owner: str) -> None:
    """Write a held vector or an (rows, size) preview into ``block`` (last row held)."""
    if value is None:
        block[:] = 0.0
        return
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (size,) or (arr.ndim == 0 and size == 1):
        block[:] = arr  # broadcast over the rows
    elif arr.ndim == 2 and arr.shape[1] == size and arr.shape[0] >= 1:
        rows = min(arr.shape[0], block.shape[0])
        block[:rows] = arr[:rows]
        block[rows:] = arr[rows - 1]
    else:
        raise DimensionError(
            f"{name} of {owner}.solve must have shape ({size},) or (rows, {size}) with {label}={size}; "
            f"got shape {arr.shape}."
        )
