"""LinearMPC: DESIGN.md's linear MPC problem, compiled once into a ParametricQP."""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, CostTerms, Export, Step
from ..._validate import as_choice
from ...errors import InvalidParameterError, RecedeWarning
from ...qp import BACKENDS, ParametricQP, QPBackend, Status, make_backend
from ...sets import Polytope
from ...systems import LinearSystem
from .._constraints import Constraints
from .._design import DesignedController, LinearDesign, resolve_design
from .._formulation import transcribe
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["LinearMPC"]

_OWNER = "LinearMPC"
_NAN = float("nan")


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

    Notes
    -----
    ``solve(x, r=, u_prev=, v=)``: ``r`` is (ny,) or an (Nr, ny) preview (row k-1 for y_k, last row
    held); ``u_prev`` is u(t-1) (zeros if omitted); ``v`` is (nv,) or an (Nv, nv) preview (row k is
    v(t+k), last row held; zeros if omitted). The controller keeps solver state (warm start, the last
    plan); use one controller per closed loop, and ``replace()`` for a fresh copy.
    """

    __slots__ = ("solver", "_backend")
    solver: str
    _backend: QPBackend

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
    ) -> None:
        formulation = as_choice(formulation, "formulation", owner=_OWNER, choices=("auto", "condensed", "sparse"))
        as_choice(solver, "solver", owner=_OWNER, choices=BACKENDS)
        base = resolve_design(_OWNER, model, horizon, control_horizon, weights, constraints, input_delay, u_ref,
                              x_ref, per_stage=True, tail=tail)
        problem = base.problem
        transcription = transcribe(problem, "sparse" if formulation == "sparse" else "condensed")
        if formulation != "sparse":
            lost = _condensing_lost(transcription[0], problem)
            if formulation == "auto" and lost is not None:
                formulation = "sparse"
                transcription = transcribe(problem, "sparse")
            else:
                formulation = "condensed"
                _check_hessian(transcription[0], lost)
        design = LinearDesign.transcribed(_OWNER, base, formulation, transcription)
        self._set(design=design, solver=solver, _backend=make_backend(design.qp, solver, solver_options, owner=_OWNER))

    @property
    def tail_gain(self) -> FloatArray | None:
        """K of the tail ``u_k = K x_k`` (k >= Nu) with ``tail="lqr"`` (shape (nu, nx)), else None."""
        return self.design.base.problem.tail_gain

    # -- the per-step path -----------------------------------------------------------------------
    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        design = self.design
        theta = design.parameters.build(x, r, u_prev, v, detail)
        res = self._backend.solve(theta, detail)
        status = res.status
        if status is not Status.OPTIMAL and status is not Status.INACCURATE:
            return Step(status, None, None, None, theta, res.message, res.iterations, res.solve_time)
        z = res.z
        U = z[design.u_index] if design.base.problem.tail_gain is None else \
            design.expressions["U"].evaluate(z, theta).reshape(design.horizon, -1)
        U.flags.writeable = False  # shared by the Solution and the stored plan
        if not detail:
            return Step.brief(status, U[0].copy(), U, U, theta, res.message)
        qp = design.qp
        # theta-only terms: 1/2 theta' Y theta + y0' theta + c0
        cost = res.objective + float(0.5 * qp.Y.dot(theta).dot(theta) + qp.y0.dot(theta)) + qp.c0
        slack = float(z[-1]) if design.resolved.soft else 0.0
        return Step(status, U[0].copy(), U, U, theta, res.message, res.iterations, res.solve_time, cost,
                    res.active, slack, design.prediction.of(z, theta))

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms:
        """DESIGN.md's quadratic cost: the weights that are present, with u_ref and x_ref."""
        return self.design.cost_terms("quadratic")

    def export(self) -> Export:
        """The ParametricQP, its parameter layout, the plan's indices and the predictions' expressions; ``extra``
        holds ``parameters`` (theta with the controller's checks), the controller, ``prediction`` (the lazy
        X/Y of a QP point or of an input plan: ``prediction.of(z, theta, U)``), ``control_horizon`` (Nu) and
        ``slack`` (the index in z of the soft-constraint slack, None without soft constraints)."""
        d = self.design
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
                f"formulation={self.formulation!r}, solver={self.solver!r}, on_failure={self.on_failure!r}; "
                f"QP: {qp.n_variables} variables, {qp.n_constraints} rows, {qp.n_parameters} parameters")


# the largest condition number of a condensed Hessian that double precision still solves to ~1e-6
_CONDENSED_MAX_CONDITION = 1e9
# ... and the growth rho(A)^N over the horizon beyond which that ill-conditioning is condensing's doing
_CONDENSED_MAX_GROWTH = 1e2


def _condensing_lost(qp: ParametricQP, problem: Any) -> str | None:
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
    eig = np.linalg.eigvalsh(qp.H)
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


def _check_hessian(qp: ParametricQP, lost: str | None) -> None:
    """Warn when the condensed Hessian is singular or badly conditioned, saying why."""
    if qp.n_variables == 0:
        return
    if lost is not None:
        warnings.warn(f"LinearMPC: {lost}. Use formulation='sparse' (or the default 'auto'), which keeps the "
                      "states and solves this problem accurately.", RecedeWarning, stacklevel=4)
        return
    eig = np.linalg.eigvalsh(qp.H)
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
