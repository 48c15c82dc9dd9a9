"""LinearMPC: DESIGN.md's linear MPC problem, compiled once into a ParametricQP."""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, CostTerms, Export, Solution, Step
from ..._validate import as_choice, as_float, as_matrix, describe, reject_unknown_keywords
from ...errors import InvalidParameterError, RecedeWarning
from ...qp import BACKENDS, OnlineBackend, ParametricQP, Status, make_backend
from ...sets import Polytope
from ...systems import LinearSystem
from .._constraints import Constraints
from .._design import DesignedController, LinearDesign, resolve_design
from .._formulation import transcribe
from .._online import CallOptions, Online
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["LinearMPC"]

_OWNER = "LinearMPC"
_NAN = float("nan")
_KEYWORDS = ("x", "r", "u_prev", "v", "weights", "bounds")
_OPTIMAL = Status.OPTIMAL


class LinearMPC(DesignedController):
    """Linear MPC for ``x+ = A x + B u + Bv v``, ``y = C x + Dv v`` (DESIGN.md's problem, exactly).

    Parameters
    ----------
    model : LinearSystem
        Prediction model (``D`` must be zero); a discrete-time python-control ``StateSpace`` or
        ``TransferFunction`` is read as one (``recede.systems.as_linear_system``).
    horizon : int
        Prediction horizon N >= 1.
    control_horizon : int, optional
        Number of free moves Nu (1 <= Nu <= N; default N); ``u_k = u_{Nu-1}`` for k >= Nu, or
        ``u_k = K x_k`` with ``tail="lqr"``.
    weights : Weights, optional
        Cost weights; omitted terms are absent.
    constraints : Constraints, optional
        Bounds, polytopes, soft outputs and a terminal set.
    formulation : {"auto", "condensed", "sparse"}, default "auto"
        Condensed (states eliminated, dense) or sparse (states kept, dynamics as equalities). ``"auto"``
        condenses unless that loses the problem to round-off: when the condensed Hessian's condition number
        exceeds 1e9 although an input or input-increment weight makes the problem strictly convex, and the
        predictions grow by more than 1e2 over the horizon (``rho(A)^N``: an unstable plant over a long
        horizon), it keeps the states. The attribute ``formulation`` holds the form chosen.
    solver : {"daqp", "osqp"}
        QP backend; both accept either formulation.
    on_failure : {"raise", "fallback"}
        What ``ctrl(x)`` does when a solve fails: raise, or apply the next move of the last optimal
        plan (``solve`` then reports status FALLBACK and the failure in ``cause``).
    input_delay : int
        Input delay d >= 0 of the plant, compensated by prediction (the notes' method #2): ``solve``
        takes the state of ``model.with_input_delay(d)`` (x, then the queued inputs, oldest first) and
        plans from the predicted ``x(t+d)``; references and previews then start at ``t+d``.
    u_ref, x_ref : array_like, optional
        Targets of the input weight and of the terminal weight (default zeros).
    tail : {"hold", "lqr"}, default "hold"
        The inputs after the control horizon: held (``u_k = u_{Nu-1}``), or the LQR feedback
        ``u_k = K x_k`` (k = Nu..N-1) with ``K`` (``tail_gain``) the LQR gain of ``(A, B, Qx + C' Qy C, Ru)``
        (``Rdu`` is not in it; ``u = K x``, sign inside K; K acts on x_k itself, not on a tracking error).
        Their bounds become rows of the QP, their increments are constrained at every stage. Such a
        controller has no ``export`` (its plan is not a selection of the QP's variables).
    solver_options : mapping, optional
        Settings passed to the backend (DAQP ``settings`` keys or OSQP ``setup`` keywords).
    contraction : float, optional
        The contraction constraint (Polak and Yang 1993; Bemporad 1998) ``||M x_1||_inf <= alpha ||M x_0||_inf``
        with ``alpha`` in [0, 1): the first predicted state is closer to the origin than the state, by the factor
        alpha. x_0 is the measured state (x(t+d) predicted, with an input delay d). Its bound is not affine in
        the state, so it is set at every solve (hard rows; a controller with it has no ``export``).
    contraction_weight : array_like, optional
        M of shape (m, nx) (default the identity): the norm ``||M x||_inf`` that contracts.

    Notes
    -----
    ``solve(x, r=, u_prev=, v=, weights=, bounds=)``: ``r`` is (ny,) or an (Nr, ny) preview (row k-1 for y_k,
    last row held); ``u_prev`` is u(t-1) (zeros if omitted); ``v`` is (nv,) or an (Nv, nv) preview (row k is
    v(t+k), last row held; zeros if omitted). The controller keeps solver state (warm start, the last
    plan); use one controller per closed loop, and ``replace()`` for a fresh copy.

    Per-call changes (``weights=``, ``bounds=`` of ``solve`` and ``ctrl(x)``) hold for that call only and give
    the moves of a controller rebuilt with them, without a new transcription. ``weights`` is a ``Weights``
    (or a mapping of its terms) holding the terms to change, the others keep their design values (pass 0 to
    drop a term): the cost is weighed anew from the terms the transcription kept and the Hessian refactored
    (the backend for the last weights is kept, so repeating them costs nothing more; DAQP refactors its dense
    Hessian, OSQP updates its values, or sets up again when the sparsity pattern grows). A term absent at
    design may be added unless it needs a parameter the QP lacks (``y`` needs ``r``, ``du`` needs
    ``u_prev``); with ``tail="lqr"`` or ``terminal_set="mpi"`` the weights y, x, u define the rows and stay.
    ``bounds`` maps ``"u"``, ``"du"``, ``"y"``, ``"x"``, ``"e"`` to ``(lo, hi)`` (each side None, a scalar,
    (n,) for every stage or (N, n) per stage in Constraints' convention) or a magnitude c, and
    ``"terminal"`` to False to drop the terminal set's rows. A bound replaces the design's (the whole field);
    an infinite one removes a row; a finite bound where the design has no row (infinite there at design) is
    refused: design with a large finite bound to change it per call, or use ``replace``. The held move takes
    the tightest bounds of the stages it covers (k >= Nu - 1). The fallback of ``on_failure="fallback"``
    keeps the design's input bounds.

    With the contraction constraint, ``V(x) = ||M x||_inf`` decreases by the factor alpha at every step of the
    nominal closed loop while the QP stays feasible, so M x(t) converges to 0 geometrically (with M of full
    column rank, x(t) does). The constraint does not make the QP feasible: from a state where no move
    contracts the norm, the solve reports INFEASIBLE.
    """

    __slots__ = ("solver", "_backend", "_online", "_per_solve")
    solver: str
    _backend: OnlineBackend
    _online: Online
    _per_solve: bool

    def __init__(
        self,
        model: LinearSystem,
        horizon: int,
        *,
        control_horizon: int | None = None,
        weights: Weights | None = None,
        constraints: Constraints | None = None,
        formulation: str = "auto",
        solver: str = "daqp",
        on_failure: str = "raise",
        input_delay: int = 0,
        u_ref: Any = None,
        x_ref: Any = None,
        solver_options: Mapping[str, Any] | None = None,
        tail: str = "hold",
        contraction: Any = None,
        contraction_weight: Any = None,
    ) -> None:
        formulation = as_choice(formulation, "formulation", owner=_OWNER, choices=("auto", "condensed", "sparse"))
        as_choice(solver, "solver", owner=_OWNER, choices=BACKENDS)
        alpha = _contraction_factor(contraction, contraction_weight)
        base = resolve_design(_OWNER, model, horizon, control_horizon, weights, constraints, input_delay, u_ref,
                              x_ref, per_stage=True, tail=tail)
        contract = None
        if alpha is not None:
            nx = base.model.nx
            M = np.eye(nx) if contraction_weight is None else as_matrix(
                contraction_weight, "contraction_weight", owner=_OWNER, shape=(None, nx), labels=("m", "nx"))
            if M.shape[0] < 1:
                raise InvalidParameterError(
                    f"The 'contraction_weight' parameter of {_OWNER} needs at least one row; got shape {M.shape}.")
            M.flags.writeable = False
            contract = (alpha, M)
            base = dataclasses.replace(base, problem=dataclasses.replace(base.problem, contraction=contract))
        problem = base.problem
        transcription = transcribe(problem, "sparse" if formulation == "sparse" else "condensed")
        if formulation != "sparse":
            qp = transcription.qp
            eig = np.linalg.eigvalsh(qp.H) if qp.n_variables else np.zeros(0)  # once, for both checks
            lost = _condensing_lost(qp, problem, eig)
            if formulation == "auto" and lost is not None:
                formulation = "sparse"
                transcription = transcribe(problem, "sparse")
            else:
                formulation = "condensed"
                _check_hessian(qp, lost, eig)
        design = LinearDesign.transcribed(_OWNER, base, formulation, transcription)
        backend: Any = make_backend(design.qp, solver, solver_options, owner=_OWNER)
        self._set(design=design, solver=solver, _backend=backend,
                  _online=Online(design, solver, solver_options, _OWNER), _per_solve=contract is not None)

    @property
    def tail_gain(self) -> FloatArray | None:
        """K of the tail ``u_k = K x_k`` (k >= Nu) with ``tail="lqr"`` (shape (nu, nx)), else None."""
        return self.design.base.problem.tail_gain

    # -- the per-step path -----------------------------------------------------------------------
    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, weights: Any = None,
              bounds: Any = None, **unknown: Any) -> Solution:
        """Solve at ``x``; never raises for a failed solve: the Solution's ``status`` says what happened.

        Parameters
        ----------
        x : array_like
            The measured state (of ``model.with_input_delay(d)`` with an input delay d).
        r : array_like, optional
            Output reference, (ny,) held or an (Nr, ny) preview.
        u_prev : array_like, optional
            The input applied at the previous step.
        v : array_like, optional
            Measured disturbance, (nv,) held or an (Nv, nv) preview.
        weights : Weights or mapping, optional
            Weights for this call only: the terms given replace the design's (the class docstring says which).
        bounds : mapping, optional
            Bounds for this call only: ``{"u": (lo, hi), "du": ..., "y": ..., "x": ..., "e": ...,
            "terminal": False}`` with (n,) or (N, n) sides (the class docstring says which).

        Returns
        -------
        Solution

        Raises
        ------
        InvalidParameterError
            For weights or bounds that change the QP's structure, or are malformed (a per-call change is
            checked before the solve).
        """
        if unknown:
            reject_unknown_keywords(f"{_OWNER}.solve", unknown, _KEYWORDS)
        call = None if weights is None and bounds is None else self._online.call(weights, bounds, "solve")
        return self._solution(self._policy.settle(self, self._step(x, r, u_prev, v, True, call), u_prev))

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, weights: Any = None,
                 bounds: Any = None, **unknown: Any) -> NDArray[np.float64]:
        """The move to apply at ``x``: ``solve(x, ...).u``, checked.

        Parameters
        ----------
        x, r, u_prev, v, weights, bounds : see solve
            As in :meth:`solve`.

        Returns
        -------
        ndarray, shape (nu,)
            The move (the fallback move with ``on_failure="fallback"``).

        Raises
        ------
        InfeasibleError, SolverError
            When the solve is neither OPTIMAL nor a FALLBACK.
        """
        if unknown:
            reject_unknown_keywords(f"{_OWNER}.__call__", unknown, _KEYWORDS)
        call = None if weights is None and bounds is None else self._online.call(weights, bounds, "__call__")
        step = self._step(x, r, u_prev, v, False, call)
        if step[0] is _OPTIMAL:  # the base's bookkeeping of an optimal step (Controller._checked_move), inlined
            memory = self._memory
            memory.plan, memory.age = step[3], 0
            return step[1]  # type: ignore[return-value]  # an OPTIMAL step always has its move
        return self._checked_move(step, u_prev)

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool, call: CallOptions | None = None) -> Step:
        design = self.design
        theta = design.parameters.build(x, r, u_prev, v, detail)
        cost = None
        if call is None and not self._per_solve:
            res = self._backend.solve(theta, detail)
        else:
            backend, cost, bounds = call if call is not None else (None, None, None)
            if self._per_solve:
                bounds = self._online.per_solve(bounds, theta)
            res = (backend or self._backend).solve(theta, detail, bounds)
        status = res.status
        if status is not Status.OPTIMAL and status is not Status.INACCURATE:
            return Step(status, None, None, None, theta, res.message, res.iterations, res.solve_time)
        z = res.z
        U = z[design.u_index] if design.base.problem.tail_gain is None else \
            design.expressions["U"].evaluate(z, theta).reshape(design.horizon, -1)
        U.flags.writeable = False  # shared by the Solution and the stored plan
        if not detail:
            return Step.brief(status, U[0].copy(), U, U, theta, res.message)
        qp: Any = cost if cost is not None else design.qp
        # theta-only terms: 1/2 theta' Y theta + y0' theta + c0
        value = res.objective + float(0.5 * qp.Y.dot(theta).dot(theta) + qp.y0.dot(theta)) + qp.c0
        slack = float(z[-1]) if design.resolved.soft else 0.0
        return Step(status, U[0].copy(), U, U, theta, res.message, res.iterations, res.solve_time, value,
                    res.active, slack, design.prediction.of(z, theta))

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms | None:
        """DESIGN.md's quadratic cost: the weights that are present, with u_ref and x_ref (None with weights given
        per stage: a stage cost that varies along the horizon has no closed-loop counterpart)."""
        if self.weights.staged:
            return None
        return self.design.cost_terms("quadratic")

    def export(self) -> Export:
        """The ParametricQP, its parameter layout, the plan's indices and the predictions' expressions; ``extra``
        holds ``parameters`` (theta with the controller's checks), the controller, ``prediction`` (the lazy
        X/Y of a QP point or of an input plan: ``prediction.of(z, theta, U)``), ``control_horizon`` (Nu) and
        ``slack`` (the index in z of the soft-constraint slack, None without soft constraints)."""
        d = self.design
        if self._per_solve:
            raise InvalidParameterError(
                f"{_OWNER}.export: the contraction constraint's bound alpha ||M x||_inf is not affine in the state, "
                "so the QP is not a ParametricQP over theta; code generation, explicit MPC and the analyses need a "
                "controller without contraction=.")
        if self.tail_gain is not None:
            raise InvalidParameterError(
                f"{_OWNER}.export: with tail='lqr' the planned inputs after the control horizon are K x_k, not "
                "entries of the QP's variables, so the export (u_index) cannot state the plan; code generation, "
                "explicit MPC and the analyses need tail='hold'.")
        slack = d.qp.n_variables - 1 if d.resolved.soft else None
        return Export(d.qp, d.layout, d.u_index, d.expressions, d.model, d.horizon, d.input_delay, d.formulation,
                      self.solver, {"parameters": self.parameters, "controller": self, "prediction": d.prediction,
                                    "control_horizon": d.control_horizon, "slack": slack})

    def _summary(self) -> str:
        qp = self.qp
        return (f"nx={self.model.nx}, nu={self.nu}, ny={self.ny}, nv={self.nv}, horizon={self.horizon}, "
                f"control_horizon={self.control_horizon}, input_delay={self.input_delay}, "
                f"formulation={self.formulation!r}, solver={self.solver!r}, on_failure={self.on_failure!r}"
                + (f", contraction={self._online.contraction_factor:g}" if self._per_solve else "") + "; "
                f"QP: {qp.n_variables} variables, {qp.n_constraints} rows, {qp.n_parameters} parameters")


# the largest condition number of a condensed Hessian that double precision still solves to ~1e-6
_CONDENSED_MAX_CONDITION = 1e9
# ... and the growth rho(A)^N over the horizon beyond which that ill-conditioning is condensing's doing
_CONDENSED_MAX_GROWTH = 1e2


def _condensing_lost(qp: ParametricQP, problem: Any, eig: FloatArray) -> str | None:
    """Why the condensed QP is numerically unsound although the problem is strictly convex, or None.

    The problem is strictly convex in the free moves when Ru or Rdu is positive definite (the slack has its
    own weight); its condensed Hessian then has a positive smallest eigenvalue in exact arithmetic. When the
    computed one is not, or the condition number is beyond ``_CONDENSED_MAX_CONDITION``, and the predictions
    grow (``rho(A)^N``, which no change of units alters, beyond ``_CONDENSED_MAX_GROWTH``), that growth has
    swamped the input weights in round-off. Without it the cause is the variables' scaling (``scaled_mpc``).
    """
    if qp.n_variables == 0:
        return None
    definite = [W for W in (problem.Ru, problem.Rdu) if np.any(W)]
    if not any(np.linalg.eigvalsh(W).min() > 1e-12 * np.abs(W).max() for W in definite):
        return None  # singular by design (no definite input weight): condensing is not the cause
    top, low = float(eig.max()), float(eig.min())
    if low > 0.0 and top / low <= _CONDENSED_MAX_CONDITION:
        return None
    radius = float(np.abs(np.linalg.eigvals(problem.A)).max())
    if max(radius, 1.0) ** problem.horizon < _CONDENSED_MAX_GROWTH:
        return None  # ill-conditioned without growth (badly scaled variables): keeping states does not help
    condition = "numerically singular" if low <= 0.0 else f"ill-conditioned (condition number {top / low:.1e})"
    return (f"the condensed QP Hessian is {condition} (eigenvalues {low:.2e}..{top:.2e}) although the input "
            f"weights make the problem strictly convex: the predictions grow as A^k (spectral radius "
            f"{radius:.3g}) over the horizon of {problem.horizon}")


def _check_hessian(qp: ParametricQP, lost: str | None, eig: FloatArray) -> None:
    """Warn when the condensed Hessian (eigenvalues ``eig``) is singular or badly conditioned, saying why."""
    if qp.n_variables == 0:
        return
    if lost is not None:
        warnings.warn(f"LinearMPC: {lost}. Use formulation='sparse' (or the default 'auto'), which keeps the "
                      "states and solves this problem accurately.", RecedeWarning, stacklevel=4)
        return
    top = float(eig.max())
    if top <= 0.0:
        warnings.warn("The QP Hessian of LinearMPC is zero: no cost term depends on the inputs, so any "
                      "feasible plan is optimal. Add weights.", RecedeWarning, stacklevel=4)
    elif eig.min() <= 1e-12 * top:
        warnings.warn(
            f"The QP Hessian of LinearMPC is singular (eigenvalues {eig.min():.2e}..{top:.2e}); add an input "
            "or input-increment weight (Weights(u=...) or Weights(du=...)) for a unique solution.",
            RecedeWarning, stacklevel=4,
        )
    elif top / eig.min() > 1e10:
        warnings.warn(f"The QP Hessian of LinearMPC is ill-conditioned (condition number {top / eig.min():.2e}); "
                      "consider scaling the model's variables.", RecedeWarning, stacklevel=4)


def _contraction_factor(alpha: Any, weight: Any) -> float | None:
    """alpha of the contraction constraint, checked (None without one)."""
    if alpha is None:
        if weight is not None:
            raise InvalidParameterError(
                f"The 'contraction_weight' parameter of {_OWNER} needs contraction=alpha; got a weight without it.")
        return None
    value = as_float(alpha, "contraction", owner=_OWNER, minimum=0.0)
    if value >= 1.0:
        raise InvalidParameterError(
            f"The 'contraction' parameter of {_OWNER} must be a number alpha with 0 <= alpha < 1 (the factor by "
            f"which ||M x|| must shrink in one step). Got {describe(alpha)} instead.")
    return value
