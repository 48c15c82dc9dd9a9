"""NonlinearMPC: multiple-shooting nonlinear MPC by SQP, real-time iterations or successive linearisation."""

from __future__ import annotations

import dataclasses
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..._frozen import view
from ..._controller import ConstraintSpec, Controller, CostTerms, Memory, Solution, Step
from ..._validate import as_choice, as_float, as_int, as_vector, describe
from ...errors import DimensionError, InvalidParameterError, RecedeWarning
from ...qp import Status
from ...systems import NonlinearSystem
from ...systems import casadi_function
from .._constraints import Constraints
from .._design import checked_design
from .._weights import Weights, lqr_terminal_weight
from ._constraint_specs import resolved_specs
from ._sqp import Iterate, Transcription, check_solver_options, sqp, transcribe_nlp

FloatArray = NDArray[np.float64]

__all__ = ["NonlinearMPC", "NonlinearSolution"]

_OWNER = "NonlinearMPC"
_MODES = ("sqp", "rti", "ltv")
_HESSIANS = ("gauss-newton", "exact")
_SOLVERS = ("daqp", "osqp")
_NAN = float("nan")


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


class _Memory(Memory):
    """Per-loop state: the last primal-dual iterate (the warm start), besides the plan for the fallback."""

    __slots__ = ("iterate",)

    def reset(self) -> None:
        self.iterate: Iterate | None = None
        super().reset()


class NonlinearMPC(Controller):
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

    __slots__ = ("system", "horizon", "weights", "constraints", "mode", "hessian", "solver", "max_iter", "tol",
                 "regularization", "u_ref", "x_ref", "Qy", "Qx", "Ru", "Rdu", "P", "_resolved", "_tr", "_options",
                 "_keep", "n_nonlinear")
    solution_type: ClassVar[type[Solution]] = NonlinearSolution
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
        if not isinstance(system, NonlinearSystem):
            raise InvalidParameterError(f"The 'system' parameter of {_OWNER} must be a NonlinearSystem; got "
                                        f"{describe(system)}. Wrap a LinearSystem's matrices as "
                                        "NonlinearSystem(lambda x, u: A @ x + B @ u, nx, nu, dt=dt, time='discrete').")
        N = as_int(horizon, "horizon", owner=_OWNER, minimum=1)
        mode = as_choice(mode, "mode", owner=_OWNER, choices=_MODES)
        hessian = as_choice(hessian, "hessian", owner=_OWNER, choices=_HESSIANS)
        solver = as_choice(solver, "solver", owner=_OWNER, choices=_SOLVERS)
        iters = as_int(max_iter, "max_iter", owner=_OWNER, minimum=1)
        tol_ = as_float(tol, "tol", owner=_OWNER, minimum=0.0, strict=True)
        reg = as_float(regularization, "regularization", owner=_OWNER, minimum=0.0)
        if hessian == "exact" and system.derivatives != "casadi":
            raise InvalidParameterError(f"hessian='exact' of {_OWNER} needs exact derivatives, but the system's come "
                                        "from finite differences; use hessian='gauss-newton'.")
        weights, constraints = checked_design(weights, constraints, _OWNER)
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
        W: dict[str, Any] = weights.resolve(nx, nu, ny, owner=_OWNER)._asdict()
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
        self._set(system=system, horizon=N, weights=weights, constraints=constraints, mode=mode, hessian=hessian,
                  solver=solver, max_iter=iters, tol=tol_, regularization=reg, u_ref=u_ref_, x_ref=x_ref_,
                  _resolved=resolved, _tr=tr, _options=dict(solver_options or {}), _keep=keep, n_nonlinear=ng,
                  **weights_)

    # -- views -------------------------------------------------------------------------------------
    model: NonlinearSystem = view("system", "The prediction model (the ``system`` argument).")

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Resolved bounds ``{"u", "du", "y", "x"} -> (lo, hi)`` (infinite where absent)."""
        return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self._resolved.bounds.items()}

    def _new_memory(self) -> _Memory:
        return _Memory()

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

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """One SQP (or RTI/LTV) solve from the warm start. OPTIMAL and INACCURATE keep their iterate as the next
        warm start (an inexact iterate is still the best there is) and report their point."""
        p = self._parameters(x, r, u_prev, v, f"{_OWNER}.solve")
        start = time.perf_counter()
        tr = self._tr
        guess = self._initial(p)
        if self.mode == "ltv":  # relinearise about the model's own rollout of the shifted inputs
            U, _, eps = tr.split(guess.z)
            lo, hi = self._resolved.bounds["u"]
            U = np.clip(U, lo, hi)
            guess = Iterate(tr.pack(U, tr.rollout(p[: tr.nx], U), eps), guess.y)
        result = sqp(tr, p, guess, mode=self.mode, hessian="gauss-newton" if self.mode == "ltv" else self.hessian,
                     solver=self.solver, max_iter=self.max_iter, tol=self.tol, regularization=self.regularization,
                     solver_options=self._options)
        elapsed = time.perf_counter() - start
        status = result.status
        if status is not Status.OPTIMAL and status is not Status.INACCURATE:
            return Step(status, None, None, None, p, result.message, result.iterations, elapsed, _NAN, (), _NAN,
                        extra=_measures(_NAN, _NAN, result.history))
        self._memory.iterate = result.iterate
        U, X, eps = tr.split(result.iterate.z)
        U = U.copy()
        U.flags.writeable = False  # shared by the Solution and the stored plan
        extra = _measures(result.kkt, result.infeasibility, result.history)
        if not detail:
            return Step(status, U[0].copy(), U, U, p, result.message, result.iterations, elapsed, result.cost,
                        extra=extra)
        y = result.iterate.y
        bounds_active = np.flatnonzero(np.abs(y[tr.nc + tr.ng:]) > 1e-9)
        rows_active = np.flatnonzero(np.abs(y[tr.nc: tr.nc + tr.ng]) > 1e-9) + tr.nz
        active = tuple(np.concatenate([bounds_active, rows_active]).tolist())
        return Step(status, U[0].copy(), U, U, p, result.message, result.iterations, elapsed, result.cost, active,
                    eps, self._predictions(np.vstack([p[:tr.nx], X])), extra=extra)

    def _predictions(self, X: FloatArray) -> Callable[[str], FloatArray]:
        """``what -> array`` for the states X (N+1, nx) and their outputs h(x_k), computed once on first use."""
        tr = self._tr
        zero = np.zeros(tr.nu)
        X.flags.writeable = False
        cache: dict[str, FloatArray] = {"X": X}

        def predict(what: str) -> FloatArray:
            if what not in cache:
                Y = np.array([np.asarray(tr.output(xk, zero), dtype=np.float64).reshape(-1) for xk in X])
                Y.flags.writeable = False
                cache["Y"] = Y
            return cache[what]

        return predict

    def _hold(self, u_prev: Any, failed: Step) -> FloatArray:
        """u_prev (zeros when omitted) projected onto the input bounds."""
        lo, hi = self._resolved.bounds["u"]
        return np.clip(failed.context[-self.nu:], lo, hi)

    def _fallback_predict(self, context: Any, U: FloatArray) -> Callable[[str], FloatArray]:
        x0 = context[: self.nx]
        return self._predictions(np.vstack([x0, self._tr.rollout(x0, U)]))

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        """The base's fallback (the shifted last plan, else u_prev held), with the model's rollout as X."""
        step = Controller._fallback(self, failed, u_prev)
        history = (failed.extra or {}).get("history", ())
        return step._replace(extra=_measures(_NAN, _NAN, history))

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms:
        """DESIGN.md's quadratic cost terms that are present (``Qx`` and ``P`` weigh ``x - x_ref``), u_ref, x_ref."""
        weights = {name: W for name, W in (("Qy", self.Qy), ("Qx", self.Qx), ("Ru", self.Ru), ("Rdu", self.Rdu),
                                           ("P", self.P)) if np.any(W)}
        return CostTerms("quadratic", weights, self.u_ref, self.x_ref)

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """Bounds and polytopes per signal (soft where softened) and the terminal set; the nonlinear
        constraints g(x, u) <= 0 have no signal of the protocol and are not listed."""
        return resolved_specs(self._resolved)

    def _summary(self) -> str:
        tr = self._tr
        return (f"nx={self.nx}, nu={self.nu}, ny={self.ny}, horizon={self.horizon}, mode={self.mode!r}, "
                f"hessian={self.hessian!r}, solver={self.solver!r}, on_failure={self.on_failure!r}; NLP: {tr.nz} "
                f"variables, {tr.nc} equalities, {tr.ng} inequality rows")


def _measures(kkt: float, infeasibility: float, history: Any) -> dict[str, Any]:
    """The extra fields of a NonlinearSolution."""
    return {"kkt_residual": kkt, "infeasibility": infeasibility, "history": tuple(history)}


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
    return lqr_terminal_weight(A, B, W["Qx"] + C.T @ W["Qy"] @ C, W["Ru"])
