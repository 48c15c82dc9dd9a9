"""NonlinearMPC: multiple-shooting nonlinear MPC by SQP, real-time iterations or successive linearisation."""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._validate import as_choice, as_float, as_int, as_vector, as_weight, checked_keywords, describe
from ...control import dare
from ...errors import DimensionError, InvalidParameterError, RecedeWarning
from ...qp import Status
from ...systems import NonlinearSystem
from ...systems._nonlinear import casadi_function
from .._constraints import Constraints
from .._predictive import rebuild_controller, reject_keywords
from .._solution import Solution
from ._sqp import Iterate, SQPResult, Transcription, check_solver_options, sqp, transcribe_nlp
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["NonlinearMPC", "NonlinearSolution"]

_OWNER = "NonlinearMPC"
_MODES = ("sqp", "rti", "ltv")
_HESSIANS = ("gauss-newton", "exact")
_SOLVERS = ("daqp", "osqp")


@dataclass(frozen=True, eq=False)
class NonlinearSolution(Solution):
    """A :class:`Solution` with the NLP's optimality measures at the returned plan.

    Attributes
    ----------
    kkt_residual : float
        max of the inf-norms of the Lagrangian's gradient and of the constraint violation
        (multipliers from the last QP); NaN for a failed solve. Status OPTIMAL means it is at most
        ``tol``; INACCURATE (the SQP stalled above ``tol``) comes with the last iterate, whose residual
        this is.
    infeasibility : float
        inf-norm of the constraint violation (dynamics defects included).
    history : tuple of float
        The KKT residual at the start and after every SQP iteration.
    """

    __slots__ = ("kkt_residual", "infeasibility", "history")
    kkt_residual: float
    infeasibility: float
    history: tuple[float, ...]


class _Memory:
    """Per-loop state: the last primal-dual iterate (the warm start) and the plan for the fallback."""

    __slots__ = ("iterate", "plan", "age")

    def __init__(self) -> None:
        self.iterate: Iterate | None = None
        self.plan: FloatArray | None = None
        self.age = 0


def _resolve_weights(weights: Any, system: NonlinearSystem) -> dict[str, FloatArray | str]:
    def weight(value: Any, name: str, size: int, label: str) -> FloatArray:
        if value is None:
            return np.zeros((size, size))
        return as_weight(value, f"Weights.{name}", size=size, label=label)

    nx, nu, ny = system.nx, system.nu, system.ny
    out: dict[str, FloatArray | str] = {
        "Qy": weight(weights.y, "y", ny, "ny"), "Qx": weight(weights.x, "x", nx, "nx"),
        "Ru": weight(weights.u, "u", nu, "nu"), "Rdu": weight(weights.du, "du", nu, "nu"),
    }
    out["P"] = "lqr" if isinstance(weights.terminal, str) else weight(weights.terminal, "terminal", nx, "nx")
    return out


class NonlinearMPC:
    """Nonlinear MPC of a :class:`recede.systems.NonlinearSystem` by multiple shooting.

    The problem (DESIGN.md's quadratic cost with the nonlinear model ``x+ = F(x, u)``, ``y = h(x)``)::

        min  sum_{k=1..N} (y_k - r_k)' Qy (y_k - r_k) + (x_k - x_ref)' Qx (x_k - x_ref)
           + sum_{k=0..N-1} (u_k - u_ref)' Ru (u_k - u_ref) + du_k' Rdu du_k
           + (x_N - x_ref)' P (x_N - x_ref) + rho * eps^2
        s.t. x_{k+1} = F(x_k, u_k), x_0 = x                          (multiple-shooting equalities)
             u bounds and polytopes, du bounds (k = 0..N-1); y, x bounds and polytopes (k = 1..N),
             softened by eps >= 0 where Constraints(soft=...) says; x_N in the terminal set;
             g(x_k, u_k) <= 0 (+ eps with nonlinear_soft)                 k = 0..N-1

    Parameters
    ----------
    system : NonlinearSystem
        Prediction model; its output must not depend on u.
    horizon : int
        Prediction horizon N >= 1.
    weights : Weights, optional
        As for :class:`LinearMPC`; ``Qx`` weighs ``x_k - x_ref``. ``terminal="lqr"`` takes the DARE
        of the linearisation at ``(x_ref, u_ref)``.
    constraints : Constraints, optional
        Bounds, polytopes, soft outputs/states and a terminal set (not ``"mpi"``).
    nonlinear_constraints : callable or casadi.Function, optional
        ``g(x, u)`` returning ng values, imposed as ``g(x_k, u_k) <= 0`` for k = 0..N-1.
    nonlinear_soft : float, optional
        Soften the nonlinear constraints with the slack ``eps`` at penalty ``rho`` (equal to the rho of
        ``constraints.soft`` if both are given: there is one slack).
    mode : {"sqp", "rti", "ltv"}, default "sqp"
        ``"sqp"``: SQP to convergence with an l1-merit line search, warm-started from the shifted
        previous solution. ``"rti"``: real-time iteration, one full QP step per call from the shifted
        primal-dual iterate. ``"ltv"``: successive linearisation, one QP about the model's rollout of
        the shifted input plan (no state defects).
    hessian : {"gauss-newton", "exact"}, default "gauss-newton"
        QP Hessian: ``2 J_R' J_R`` of the cost residuals, or the exact Hessian of the Lagrangian with
        its eigenvalues raised to ``regularization`` (dense; for small problems).
    solver : {"daqp", "osqp"}, default "daqp"
        DAQP on the condensed QP (state steps eliminated) or OSQP on the sparse QP.
    max_iter : int, default 50
        SQP iteration limit (mode "sqp"); the status is ITERATION_LIMIT when it is hit.
    tol : float, default 1e-6
        OPTIMAL when the KKT residual (see :class:`NonlinearSolution`) is at most ``tol``; a solve that
        stalls above it (a step below round-off, or no merit decrease) is INACCURATE and returns its last
        iterate (``ctrl(x)`` treats it as a failure: it raises, or applies the fallback).
    regularization : float, default 1e-8
        Added to the QP Hessian's diagonal.
    on_failure : {"raise", "fallback"}, default "raise"
        As for :class:`LinearMPC`; the fallback plays the last good plan, shifted.
    u_ref, x_ref : array_like, optional
        Input and state targets (zeros by default).
    solver_options : mapping, optional
        Settings for DAQP (``daqp.solve`` keywords) or OSQP (``setup`` keywords).

    Notes
    -----
    ``solve(x, r=, u_prev=)``: ``r`` is (ny,) held or an (Nr, ny) preview (row k-1 for y_k); ``u_prev``
    is u(t-1) (zeros if omitted). The controller keeps its warm start; use one per closed loop and
    ``replace()`` for a fresh copy. Derivatives come from the system (CasADi, or finite differences).
    """

    __slots__ = ("_args", "system", "horizon", "weights", "constraints", "mode", "hessian", "solver", "max_iter",
                 "tol", "regularization", "on_failure", "u_ref", "x_ref", "Qy", "Qx", "Ru", "Rdu", "P", "_resolved",
                 "_tr", "_options", "_memory", "_keep", "n_nonlinear")
    _loop_state: tuple[str, ...] = ("_memory",)
    _args: dict[str, Any]
    system: NonlinearSystem
    horizon: int
    weights: Weights
    constraints: Constraints
    mode: str
    hessian: str
    solver: str
    max_iter: int
    tol: float
    regularization: float
    on_failure: str
    u_ref: FloatArray
    x_ref: FloatArray
    Qy: FloatArray
    Qx: FloatArray
    Ru: FloatArray
    Rdu: FloatArray
    P: FloatArray
    _resolved: Any
    _tr: Transcription
    _options: dict[str, Any]
    _memory: _Memory
    _keep: list[Any]
    n_nonlinear: int

    @checked_keywords
    def __init__(
        self,
        system: NonlinearSystem,
        horizon: int,
        *,
        weights: Weights | None = None,
        constraints: Constraints | None = None,
        nonlinear_constraints: Any = None,
        nonlinear_soft: float | None = None,
        mode: str = "sqp",
        hessian: str = "gauss-newton",
        solver: str = "daqp",
        max_iter: int = 50,
        tol: float = 1e-6,
        regularization: float = 1e-8,
        on_failure: str = "raise",
        u_ref: Any = None,
        x_ref: Any = None,
        solver_options: Mapping[str, Any] | None = None,
    ) -> None:
        args = dict(system=system, horizon=horizon, weights=weights, constraints=constraints,
                    nonlinear_constraints=nonlinear_constraints, nonlinear_soft=nonlinear_soft, mode=mode,
                    hessian=hessian, solver=solver, max_iter=max_iter, tol=tol, regularization=regularization,
                    on_failure=on_failure, u_ref=u_ref, x_ref=x_ref, solver_options=solver_options)
        if not isinstance(system, NonlinearSystem):
            raise InvalidParameterError(f"The 'system' parameter of {_OWNER} must be a NonlinearSystem; got "
                                        f"{describe(system)}. Wrap a LinearSystem's matrices as "
                                        "NonlinearSystem(lambda x, u: A @ x + B @ u, nx, nu, dt=dt, time='discrete').")
        N = as_int(horizon, "horizon", owner=_OWNER, minimum=1)
        mode = as_choice(mode, "mode", owner=_OWNER, choices=_MODES)
        hessian = as_choice(hessian, "hessian", owner=_OWNER, choices=_HESSIANS)
        solver = as_choice(solver, "solver", owner=_OWNER, choices=_SOLVERS)
        on_failure = as_choice(on_failure, "on_failure", owner=_OWNER, choices=("raise", "fallback"))
        iters = as_int(max_iter, "max_iter", owner=_OWNER, minimum=1)
        tol_ = as_float(tol, "tol", owner=_OWNER, minimum=0.0, strict=True)
        reg = as_float(regularization, "regularization", owner=_OWNER, minimum=0.0)
        if hessian == "exact" and system.derivatives != "casadi":
            raise InvalidParameterError(f"hessian='exact' of {_OWNER} needs exact derivatives, but the system's come "
                                        "from finite differences; use hessian='gauss-newton'.")
        weights = Weights() if weights is None else weights
        constraints = Constraints() if constraints is None else constraints
        if not isinstance(weights, Weights):
            raise InvalidParameterError(f"The 'weights' parameter of {_OWNER} must be a Weights; got "
                                        f"{describe(weights)}.")
        if not isinstance(constraints, Constraints):
            raise InvalidParameterError(f"The 'constraints' parameter of {_OWNER} must be a Constraints; got "
                                        f"{describe(constraints)}.")
        if isinstance(constraints.terminal_set, str):
            raise InvalidParameterError(f"Constraints.terminal_set='mpi' is a linear construction; {_OWNER} takes a "
                                        "Polytope terminal set (for example one computed for the linearisation).")
        if solver_options is not None and not isinstance(solver_options, Mapping):
            raise InvalidParameterError(f"solver_options of {_OWNER} must be a mapping; got "
                                        f"{describe(solver_options)}.")
        check_solver_options(solver, solver_options or {}, _OWNER)
        _check_output(system)
        nx, nu, ny = system.nx, system.nu, system.ny
        u_ref_ = np.zeros(nu) if u_ref is None else as_vector(u_ref, "u_ref", owner=_OWNER, size=nu, label="nu")
        x_ref_ = np.zeros(nx) if x_ref is None else as_vector(x_ref, "x_ref", owner=_OWNER, size=nx, label="nx")
        W = _resolve_weights(weights, system)
        if isinstance(W["P"], str):
            W["P"] = _lqr_terminal(system, W, x_ref_, u_ref_)
        resolved = constraints.resolve({"u": nu, "du": nu, "y": ny, "x": nx}, _OWNER)
        keep: list[Any] = []
        g_fun, ng = None, 0
        if nonlinear_constraints is not None:
            g_fun, keep, note = casadi_function(nonlinear_constraints, (nx, nu), "nonlinear_constraints", _OWNER)
            ng = int(g_fun.size1_out(0))
            if note is not None and hessian == "exact":
                raise InvalidParameterError(f"hessian='exact' of {_OWNER} needs exact derivatives, but "
                                            f"nonlinear_constraints gets finite differences ({note}).")
            if note is not None:
                warnings.warn(f"{_OWNER}: nonlinear_constraints differentiated by finite differences: {note}.",
                              RecedeWarning, stacklevel=3)
        soft_nl = nonlinear_soft is not None
        if soft_nl:
            rho = as_float(nonlinear_soft, "nonlinear_soft", owner=_OWNER, minimum=0.0, strict=True)
            if ng == 0:
                raise InvalidParameterError(f"nonlinear_soft of {_OWNER} was given without nonlinear_constraints.")
            if resolved.rho and not np.isclose(resolved.rho, rho):
                raise InvalidParameterError(f"nonlinear_soft={rho:g} of {_OWNER} differs from the rho of "
                                            f"Constraints.soft ({resolved.rho:g}); there is one slack, so they must "
                                            "agree.")
            resolved = dataclasses.replace(resolved, rho=rho)
        weights_ = {key: value for key, value in W.items() if not isinstance(value, str)}
        tr = transcribe_nlp(system, N, weights_, u_ref_, x_ref_, resolved, g_fun, ng, soft_nl, hessian)
        fields = dict(_args=args, system=system, horizon=N, weights=weights, constraints=constraints, mode=mode,
                      hessian=hessian, solver=solver, max_iter=iters, tol=tol_, regularization=reg,
                      on_failure=on_failure, u_ref=u_ref_, x_ref=x_ref_, _resolved=resolved, _tr=tr,
                      _options=dict(solver_options or {}), _memory=_Memory(), _keep=keep, n_nonlinear=ng, **weights_)
        for name, value in fields.items():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            object.__setattr__(self, name, value)

    # -- protocol views ------------------------------------------------------------------------------
    @property
    def model(self) -> NonlinearSystem:
        """The prediction model (the ``system`` argument)."""
        return self.system

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self.system.nx)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self.system.nu)

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(self.system.ny)

    @property
    def nv(self) -> int:
        """Measured disturbances: none."""
        return 0

    @property
    def dt(self) -> float:
        """Sample time in seconds."""
        return float(self.system.dt)

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Resolved bounds ``{"u", "du", "y", "x"} -> (lo, hi)`` (infinite where absent)."""
        return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self._resolved.bounds.items()}

    def replace(self, **changes: Any) -> NonlinearMPC:
        """A new controller with some constructor arguments changed (fresh warm start)."""
        return type(self)(**{**self._args, **changes})

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; use ctrl.replace(...) for a changed design.")

    def __reduce__(self) -> tuple[Any, ...]:
        """Pickle as the constructor arguments (the system's functions must be picklable)."""
        return rebuild_controller, (type(self), self._args)

    # -- per-step path -------------------------------------------------------------------------------
    def _parameters(self, x: Any, r: Any, u_prev: Any, v: Any, owner: str) -> FloatArray:
        nx, nu, ny, N = self.nx, self.nu, self.ny, self.horizon
        if v is not None:
            raise InvalidParameterError(f"v was given to {owner}, but a NonlinearSystem has no measured disturbance.")
        xa = np.asarray(x, dtype=np.float64)
        if xa.shape != (nx,):
            raise DimensionError(f"x of {owner} must have shape ({nx},); got {np.shape(x)}.")
        if r is not None and not np.any(self.Qy):
            raise InvalidParameterError(f"r was given to {owner}, but the controller has no output weight "
                                        "(Weights(y=...)), so a reference would have no effect.")
        refs = np.zeros((N, ny))
        if r is not None:
            arr = np.asarray(r, dtype=np.float64)
            if arr.shape == (ny,) or (arr.ndim == 0 and ny == 1):
                refs[:] = arr
            elif arr.ndim == 2 and arr.shape[1] == ny and arr.shape[0] >= 1:
                rows = min(arr.shape[0], N)
                refs[:rows], refs[rows:] = arr[:rows], arr[rows - 1]
            else:
                raise DimensionError(f"r of {owner} must have shape ({ny},) or (rows, {ny}); got shape {arr.shape}.")
        up = np.zeros(nu) if u_prev is None else np.asarray(u_prev, dtype=np.float64).reshape(-1)
        if up.shape != (nu,):
            raise DimensionError(f"u_prev of {owner} must have shape ({nu},); got {np.shape(u_prev)}.")
        p = np.concatenate([xa, refs.reshape(-1), up])
        if not np.all(np.isfinite(p)):
            for name, value in (("x", xa), ("r", refs), ("u_prev", up)):
                if not np.all(np.isfinite(value)):
                    raise InvalidParameterError(f"{name} of {owner} must be finite; got {describe(value)}.")
        return p

    def _initial(self, p: FloatArray) -> Iterate:
        """The warm start: the shifted previous iterate, or the rollout of u_ref clipped to the bounds."""
        tr = self._tr
        x0 = p[: tr.nx]
        memory = self._memory
        n_y = tr.nc + tr.ng + tr.nz
        if memory.iterate is None:
            lo, hi = self._resolved.bounds["u"]
            U = np.tile(np.clip(self.u_ref, lo, hi), (tr.N, 1))
            X = tr.rollout(x0, U)
            return Iterate(tr.pack(U, X, 0.0), np.zeros(n_y))
        U, X, eps = tr.split(memory.iterate.z)
        U = np.vstack([U[1:], U[-1:]])
        X = np.vstack([X[1:], np.asarray(tr.dynamics(X[-1], U[-1]), dtype=np.float64).reshape(1, tr.nx)])
        y = memory.iterate.y
        nc, ng, nx = tr.nc, tr.ng, tr.nx
        yc = np.concatenate([y[nx:nc], y[nc - nx:nc]])
        yz = tr.pack(*self._shift_blocks(tr.split(y[nc + ng:])))
        return Iterate(tr.pack(U, X, eps), np.concatenate([yc, np.zeros(ng), yz]))

    @staticmethod
    def _shift_blocks(parts: tuple[FloatArray, FloatArray, float]) -> tuple[FloatArray, FloatArray, float]:
        U, X, eps = parts
        return np.vstack([U[1:], U[-1:]]), np.vstack([X[1:], X[-1:]]), eps

    def _run(self, x: Any, r: Any, u_prev: Any, v: Any, owner: str) -> tuple[SQPResult, FloatArray, float]:
        p = self._parameters(x, r, u_prev, v, owner)
        start = time.perf_counter()
        tr = self._tr
        guess = self._initial(p)
        if self.mode == "ltv":  # relinearise about the model's own rollout of the shifted inputs
            U, _, eps = tr.split(guess.z)
            lo, hi = self._resolved.bounds["u"]
            U = np.clip(U, lo, hi)
            guess = Iterate(tr.pack(U, tr.rollout(p[: tr.nx], U), eps), guess.y)
        memory = self._memory
        result = sqp(tr, p, guess, mode=self.mode, hessian="gauss-newton" if self.mode == "ltv" else self.hessian,
                         solver=self.solver, max_iter=self.max_iter, tol=self.tol, regularization=self.regularization,
                         solver_options=self._options)
        elapsed = time.perf_counter() - start
        if result.status is Status.OPTIMAL or result.status is Status.INACCURATE:
            memory.iterate = result.iterate  # an inexact iterate is still the best warm start there is
        if result.status is Status.OPTIMAL:
            U, _, _ = tr.split(result.iterate.z)
            memory.plan, memory.age = U.copy(), 0
        return result, p, elapsed

    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> NonlinearSolution:
        """Solve the nonlinear MPC problem at state ``x``; never raises for a failed solve (see ``status``).

        Parameters
        ----------
        x : array_like, shape (nx,)
            Measured state.
        r : array_like, optional
            Output reference, (ny,) held or an (Nr, ny) preview (row k-1 for y_k, last row held); zeros
            if omitted. Only with an output weight.
        u_prev : array_like, optional
            Previous applied input u(t-1), shape (nu,); zeros if omitted.
        v : None
            Not used (no measured disturbances); must be None.

        Returns
        -------
        NonlinearSolution
            The move, the plan (``X`` from the multiple-shooting states), cost, status, SQP iterations,
            wall time of the whole solve, the KKT residual.
        """
        owner = f"{_OWNER}.solve"
        if unknown:
            reject_keywords(owner, unknown)
        result, p, elapsed = self._run(x, r, u_prev, v, owner)
        tr = self._tr
        N, nu, nx = tr.N, tr.nu, tr.nx
        if result.status is Status.OPTIMAL or (result.status is Status.INACCURATE and self.on_failure == "raise"):
            U, X, eps = tr.split(result.iterate.z)
            U, X = U.copy(), np.vstack([p[:nx], X])
            Y = np.array([np.asarray(tr.output(xk, np.zeros(nu)), dtype=np.float64).reshape(-1) for xk in X])
            for arr in (U, X, Y):
                arr.flags.writeable = False
            bounds_active = np.flatnonzero(np.abs(result.iterate.y[tr.nc + tr.ng:]) > 1e-9)
            rows_active = np.flatnonzero(np.abs(result.iterate.y[tr.nc: tr.nc + tr.ng]) > 1e-9) + tr.nz
            active = tuple(np.concatenate([bounds_active, rows_active]).tolist())
            predictions = {"X": X, "Y": Y}
            return NonlinearSolution(U[0].copy(), U, result.cost, result.status, result.iterations, elapsed,
                                     active, eps, result.message, None, predictions.__getitem__, result.kkt,
                                     result.infeasibility, tuple(result.history))
        return self._failed(p, result, elapsed)

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> FloatArray:
        """The move to apply at ``x``: ``solve(x, r=r, u_prev=u_prev).u``, checked.

        Parameters
        ----------
        x, r, u_prev, v : array_like
            As in :meth:`solve`.

        Returns
        -------
        ndarray, shape (nu,)

        Raises
        ------
        InfeasibleError, SolverError
            When the solve is neither OPTIMAL nor a FALLBACK.
        """
        if unknown:
            reject_keywords(f"{_OWNER}.__call__", unknown)
        sol = self.solve(x, r=r, u_prev=u_prev, v=v)
        if sol.usable:
            return sol.u
        sol.raise_for_status()
        raise AssertionError("unreachable")  # pragma: no cover

    def _failed(self, p: FloatArray, result: SQPResult, elapsed: float) -> NonlinearSolution:
        tr = self._tr
        N, nu, nx, ny = tr.N, tr.nu, tr.nx, tr.ny
        memory = self._memory
        nan = float("nan")
        if self.on_failure == "fallback":
            memory.age += 1
            if memory.plan is not None:
                shift = min(memory.age, N - 1)
                U = np.vstack([memory.plan[shift:], np.repeat(memory.plan[-1:], shift, axis=0)])
                note = f"{result.message}; applied move {memory.age} of the plan made {memory.age} step(s) ago"
            else:
                lo, hi = self._resolved.bounds["u"]
                U = np.tile(np.clip(p[-nu:], lo, hi), (N, 1))
                note = f"{result.message}; no earlier plan, so held u_prev projected onto the input bounds"
            X = np.vstack([p[:nx], tr.rollout(p[:nx], U)])
            Y = np.array([np.asarray(tr.output(xk, np.zeros(nu)), dtype=np.float64).reshape(-1) for xk in X])
            for arr in (U, X, Y):
                arr.flags.writeable = False
            predictions = {"X": X, "Y": Y}
            return NonlinearSolution(U[0].copy(), U, nan, Status.FALLBACK, result.iterations, elapsed, (), nan, note,
                                     result.status, predictions.__getitem__, nan, nan, tuple(result.history))
        plans = {"X": np.full((N + 1, nx), nan), "Y": np.full((N + 1, ny), nan)}
        U = np.full((N, nu), nan)
        for arr in (U, *plans.values()):
            arr.flags.writeable = False
        return NonlinearSolution(np.full(nu, nan), U, nan, result.status, result.iterations, elapsed, (), nan,
                                 result.message, None, plans.__getitem__, nan, nan, tuple(result.history))

    def __repr__(self) -> str:
        tr = self._tr
        return (f"NonlinearMPC(nx={self.nx}, nu={self.nu}, ny={self.ny}, horizon={self.horizon}, mode={self.mode!r}, "
                f"hessian={self.hessian!r}, solver={self.solver!r}, on_failure={self.on_failure!r}; NLP: {tr.nz} "
                f"variables, {tr.nc} equalities, {tr.ng} inequality rows)")


def _check_output(system: NonlinearSystem) -> None:
    """The MPC's outputs are h(x_k) for k = 1..N: h must not depend on u."""
    if system.output_is_identity:
        return
    for scale in (0.3, -0.7):
        x = scale * np.sin(np.arange(1, system.nx + 1))
        u = scale * np.cos(np.arange(1, system.nu + 1))
        _, D = system.output_jacobians(x, u)
        if np.abs(D).max(initial=0.0) > 1e-9:
            raise InvalidParameterError(
                f"The output map of the system given to {_OWNER} depends on u (max |dh/du| = "
                f"{float(np.abs(D).max()):.3g}); NonlinearMPC needs y = h(x). Add a state that holds the input.")


def _lqr_terminal(system: NonlinearSystem, W: dict[str, Any], x_ref: FloatArray, u_ref: FloatArray) -> FloatArray:
    """``P = P_dare - Qt`` for the linearisation at (x_ref, u_ref), ``Qt = Qx + C' Qy C``."""
    A, B = system.jacobians(x_ref, u_ref)
    C, _ = system.output_jacobians(x_ref, u_ref)
    Qt = W["Qx"] + C.T @ W["Qy"] @ C
    Ru = W["Ru"]
    if np.linalg.eigvalsh(Ru).min() <= 1e-12 * max(1.0, float(np.abs(Ru).max())):
        raise InvalidParameterError("Weights.terminal='lqr' needs Weights.u (Ru) symmetric positive definite; got "
                                    f"min eigenvalue {np.linalg.eigvalsh(Ru).min():.3g}.")
    P = dare(A, B, Qt, Ru) - Qt
    return np.asarray(0.5 * (P + P.T))
