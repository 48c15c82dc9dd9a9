"""A linear MPC design resolved to its model's sizes, and its transcription (what LinearMPC and LPMPC share).

``resolve_design`` checks a model, horizons, weights and constraints and resolves them into the ``Problem``
of ``_formulation``; ``LinearDesign`` adds the transcription (the QP data, the parameter layout, the
expressions of the predictions) and the per-step helpers built on it (theta, the predictions). Controllers
hold one as ``design`` and expose its fields through ``design_fields``.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._frozen import view
from .._controller import ConstraintSpec, Controller, CostTerms, Step
from .._validate import as_choice, as_int, as_vector, describe
from ..control import dlqr
from ..errors import InvalidParameterError, RecedeWarning
from ..qp import ParametricQP
from ..sets import Polytope
from ..systems import LinearSystem, as_linear_system
from ._constraints import Constraints
from ._formulation import BoundSources, CostTerm, Expression, ParameterLayout, Problem, Transcription, transcribe
from ._parameters import ParameterBuilder
from ._prediction import Prediction
from ._terminal import mpi_terminal_set
from ._weights import Weights, lqr_terminal_weight

FloatArray = NDArray[np.float64]

__all__ = ["Design", "resolve_design", "resolve_weights", "last_stage", "LinearDesign", "DesignedController"]

def checked_design(weights: Any, constraints: Any, owner: str,
                   default: Weights | None = None) -> tuple[Weights, Constraints]:
    """``weights`` and ``constraints`` checked for their types, None replaced by ``default`` (``Weights()``
    unless given) and ``Constraints()``."""
    weights = (Weights() if default is None else default) if weights is None else weights
    constraints = Constraints() if constraints is None else constraints
    if not isinstance(weights, Weights):
        raise InvalidParameterError(f"The 'weights' parameter of {owner} must be a Weights; got {describe(weights)}.")
    if not isinstance(constraints, Constraints):
        raise InvalidParameterError(
            f"The 'constraints' parameter of {owner} must be a Constraints; got {describe(constraints)}.")
    return weights, constraints


@dataclass(frozen=True, eq=False)
class Design:
    """A controller design resolved to the model's sizes (the arguments, checked)."""

    __slots__ = ("model", "horizon", "control_horizon", "weights", "constraints", "input_delay", "problem")
    model: LinearSystem
    horizon: int
    control_horizon: int
    weights: Weights
    constraints: Constraints
    input_delay: int
    problem: Problem


def last_stage(W: FloatArray) -> FloatArray:
    """The weight of the last stage of a per-stage (N, n, n) weight, or the weight itself."""
    return W[-1] if W.ndim == 3 else W


def resolve_weights(owner: str, weights: Weights, model: LinearSystem, horizon: int, *, lqr_terminal: bool = True,
                    per_stage: bool = False) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """``(Qy, Qx, Ru, Rdu, P)`` of ``weights`` at the model's sizes, ``terminal="lqr"`` resolved (with the last
    stage's weights when they are given per stage); ``per_stage``: the owner takes (N, n, n) weights."""
    Qy, Qx, Ru, Rdu, P_given = weights.resolve(model.nx, model.nu, model.ny, horizon if per_stage else None, owner)
    if isinstance(P_given, str):  # "lqr"
        if not lqr_terminal:
            raise InvalidParameterError(
                f"Weights.terminal='lqr' is a quadratic construction and has no meaning in {owner}; "
                "pass a matrix P (used inside the norm, ||P (x_N - x_ref)||) or use LinearMPC.")
        Qt = last_stage(Qx) + model.C.T @ last_stage(Qy) @ model.C
        return Qy, Qx, Ru, Rdu, lqr_terminal_weight(model.A, model.B, Qt, last_stage(Ru))
    return Qy, Qx, Ru, Rdu, P_given


def resolve_design(owner: str, model: Any, horizon: Any, control_horizon: Any, weights: Any, constraints: Any,
                   input_delay: Any, u_ref: Any, x_ref: Any, *, lqr_terminal: bool = True,
                   per_stage: bool = False, tail: Any = "hold") -> Design:
    """Check every design argument and resolve weights, constraints and terminal ingredients.

    ``per_stage``: the owner transcribes per-stage constraints and weights (otherwise they are refused).
    ``tail``: ``"hold"`` (u_k = u_{Nu-1} for k >= Nu) or ``"lqr"`` (u_k = K x_k, K the LQR gain of
    (A, B, Qt, Ru), of the last stage's weights when they are given per stage). ``contraction``: ``(alpha, M)``,
    already checked, for the Problem.
    """
    model = as_linear_system(model, "model", owner)
    if np.any(model.D != 0):
        raise InvalidParameterError(
            f"The 'model' of {owner} must have no direct feedthrough (D = 0); got max |D| = "
            f"{float(np.abs(model.D).max()):g}. Add a state or a delay so that u acts through B."
        )
    N = as_int(horizon, "horizon", owner=owner, minimum=1)
    Nu = N if control_horizon is None else as_int(control_horizon, "control_horizon", owner=owner,
                                                  minimum=1, maximum=N)
    weights, constraints = checked_design(weights, constraints, owner)
    delay = as_int(input_delay, "input_delay", owner=owner, minimum=0)
    nx, nu, ny = model.nx, model.nu, model.ny
    Qy, Qx, Ru, Rdu, P = resolve_weights(owner, weights, model, N, lqr_terminal=lqr_terminal, per_stage=per_stage)
    Qt, Ru_last = last_stage(Qx) + model.C.T @ last_stage(Qy) @ model.C, last_stage(Ru)
    u_ref_ = np.zeros(nu) if u_ref is None else as_vector(u_ref, "u_ref", owner=owner, size=nu, label="nu")
    x_ref_ = np.zeros(nx) if x_ref is None else as_vector(x_ref, "x_ref", owner=owner, size=nx, label="nx")
    resolved = constraints.resolve({"u": nu, "du": nu, "y": ny, "x": nx}, owner, N if per_stage else None)
    if isinstance(constraints.terminal_set, str):  # "mpi"
        if resolved.staged:
            raise InvalidParameterError(
                f"Constraints.terminal_set='mpi' needs constraints that hold at every stage (the LQR closed loop "
                f"continues them beyond N); got {', '.join(constraints.staged)} varying over the stages in "
                f"{owner}. Pass a terminal set (a Polytope or (A, b)) instead.")
        if resolved.tracking is not None:
            raise InvalidParameterError(
                f"Constraints.terminal_set='mpi' is built from the constraints on u, y and x; the tracking-error "
                f"constraint Constraints.e depends on the reference, which it cannot carry beyond N ({owner}). "
                "Pass a terminal set (a Polytope or (A, b)) instead.")
        if Nu < N:
            warnings.warn("terminal_set='mpi' with control_horizon < horizon: the shifted plan is not "
                          "in the blocked move set, so recursive feasibility is not guaranteed.",
                          RecedeWarning, stacklevel=4)
        terminal_set, _ = mpi_terminal_set(model.A, model.B, model.C, Qt, Ru_last, resolved)
        resolved = dataclasses.replace(resolved, terminal_set=terminal_set)
    tail = as_choice(tail, "tail", owner=owner, choices=("hold", "lqr"))
    K = None
    if tail == "lqr":
        low = float(np.linalg.eigvalsh(Ru_last).min())
        if low <= 1e-12 * max(1.0, float(np.abs(Ru_last).max())):
            raise InvalidParameterError(f"tail='lqr' of {owner} needs Weights.u (Ru) symmetric positive definite "
                                        f"(the LQR gain solves a DARE); got min eigenvalue {low:.3g}.")
        K = dlqr(model.A, model.B, Qt, Ru_last)[0]
        K.flags.writeable = False
    problem = Problem(model.A, model.B, model.C, model.Bv, model.Dv, N, Nu, delay, Qy, Qx, Ru, Rdu, P,
                      u_ref_, x_ref_, resolved, K)
    return Design(model, N, Nu, weights, constraints, delay, problem)


@dataclass(frozen=True, eq=False)
class LinearDesign:
    """A resolved design with its transcription: what a controller of DESIGN.md's problem holds.

    ``qp`` is the ParametricQP of the chosen ``formulation``; ``expressions`` maps ``"X"``, ``"Y"``, ``"U"`` to
    the predictions ``S z + T theta + c``; ``u_index`` (N, nu) indexes the planned inputs in z; ``terms`` are the
    cost terms before weighting and ``sources`` where the bounds enter the QP (what per-call changes use).
    """

    __slots__ = ("base", "formulation", "qp", "layout", "expressions", "u_index", "parameters", "prediction",
                 "terms", "sources")
    base: Design
    formulation: str
    qp: ParametricQP
    layout: ParameterLayout
    expressions: dict[str, Expression]
    u_index: NDArray[np.intp]
    parameters: ParameterBuilder
    prediction: Prediction
    terms: dict[str, CostTerm]
    sources: BoundSources

    @classmethod
    def transcribed(cls, owner: str, base: Design, formulation: str,
                    transcription: Transcription | None = None) -> LinearDesign:
        """The design with its problem transcribed (or with a transcription already made)."""
        qp, layout, expr, terms, sources = (transcription if transcription is not None
                                            else transcribe(base.problem, formulation))
        model, N = base.model, base.horizon
        u_index = _u_index(expr["U"], N, model.nu, base.control_horizon)
        for arr in (u_index, base.problem.u_ref, base.problem.x_ref, base.problem.Qy, base.problem.Qx,
                    base.problem.Ru, base.problem.Rdu, base.problem.P):
            arr.flags.writeable = False
        parameters = ParameterBuilder(layout, nu=model.nu, ny=model.ny, nv=model.nv, horizon=N,
                                      input_delay=base.input_delay, owner=owner)
        return cls(base, formulation, qp, layout, expr, u_index, parameters,
                   Prediction(expr, model, N, layout, base.input_delay), terms, sources)

    # the design, as its controllers expose it
    model = property(lambda self: self.base.model)
    horizon = property(lambda self: self.base.horizon)
    control_horizon = property(lambda self: self.base.control_horizon)
    weights = property(lambda self: self.base.weights)
    constraints = property(lambda self: self.base.constraints)
    input_delay = property(lambda self: self.base.input_delay)
    resolved = property(lambda self: self.base.problem.constraints)

    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Resolved bounds ``{"u", "du", "y", "x"} -> (lo, hi)`` (infinite where absent), as copies."""
        return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self.resolved.bounds.items()}

    def cost_terms(self, kind: str = "quadratic") -> CostTerms:
        """The cost terms that are present (``kind`` "1-norm" or "inf-norm" for an LP's weights)."""
        p = self.base.problem
        weights = {name: W for name, W in (("Qy", p.Qy), ("Qx", p.Qx), ("Ru", p.Ru), ("Rdu", p.Rdu), ("P", p.P))
                   if np.any(W)}
        return CostTerms(kind, weights, p.u_ref, p.x_ref)

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """Bounds and polytopes per signal, soft where the constraints soften them; the terminal set."""
        res = self.resolved
        specs = []
        for signal, (lo, hi) in res.bounds.items():
            if np.isfinite(lo).any() or np.isfinite(hi).any():
                specs.append(ConstraintSpec(signal, "soft" if signal in res.soft else "hard", lo, hi))
        for signal, poly in res.polytopes.items():
            specs.append(ConstraintSpec(signal, "soft" if signal in res.soft else "hard", set=poly))
        if res.terminal_set is not None:
            specs.append(ConstraintSpec("x_N", "hard", set=res.terminal_set))
        return tuple(specs)


class DesignedController(Controller):
    """The small base of the controllers of DESIGN.md's linear problem (LinearMPC, LPMPC): they hold a
    ``LinearDesign`` as ``design``, and share its views, theta, the fallback's held input and predictions."""

    __slots__ = ("design",)
    design: LinearDesign

    model = property(lambda self: self.design.model, doc="Prediction model.")
    horizon = property(lambda self: self.design.horizon, doc="Prediction horizon N.")
    control_horizon = property(lambda self: self.design.control_horizon, doc="Free moves Nu.")
    weights = property(lambda self: self.design.weights, doc="The Weights as given.")
    constraints = property(lambda self: self.design.constraints, doc="The Constraints as given.")
    input_delay = property(lambda self: self.design.input_delay, doc="Input delay d compensated by prediction.")
    layout = property(lambda self: self.design.layout, doc="Where each block sits in theta.")
    formulation = property(lambda self: self.design.formulation, doc="The transcription in use.")
    qp = property(lambda self: self.design.qp, doc="The ParametricQP of the problem.")
    u_ref = property(lambda self: self.design.base.problem.u_ref, doc="Target of the input weight.")
    x_ref = property(lambda self: self.design.base.problem.x_ref, doc="Target of the terminal weight.")
    Qy = property(lambda self: self.design.base.problem.Qy, doc="Output weight ((N, ny, ny) when given per stage).")
    Qx = property(lambda self: self.design.base.problem.Qx, doc="State weight ((N, nx, nx) when given per stage).")
    Ru = property(lambda self: self.design.base.problem.Ru, doc="Input weight ((N, nu, nu) when given per stage).")
    Rdu = property(lambda self: self.design.base.problem.Rdu,
                   doc="Input-increment weight ((N, nu, nu) when given per stage).")
    P = property(lambda self: self.design.base.problem.P, doc="Terminal weight (added to the stage at k = N).")
    _resolved = property(lambda self: self.design.resolved)
    _expr = property(lambda self: self.design.expressions)
    _u_index = property(lambda self: self.design.u_index)

    @property
    def nx(self) -> int:
        """Length of the state ``solve`` expects (model.nx + input_delay * nu)."""
        return int(self.design.parameters.n_x)

    terminal_set: Polytope | None = view(
        "design.resolved.terminal_set", "The terminal set in force (computed for ``terminal_set=\"mpi\"``), or None.")

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """Resolved bounds ``{"u", "du", "y", "x"} -> (lo, hi)`` (infinite where absent)."""
        return self.design.bounds()

    def parameters(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None) -> FloatArray:
        """The parameter vector theta of the problem for this call (see ``layout``).

        Parameters
        ----------
        x, r, u_prev, v : array_like
            As in :meth:`solve`.

        Returns
        -------
        ndarray, shape (layout.size,)
            ``[x, r_1..r_N, u_prev, v_0..v_{d+N}]``, the blocks the problem uses.
        """
        return self.design.parameters.build(x, r, u_prev, v)

    def _theta(self, x: Any, r: Any, u_prev: Any, v: Any) -> FloatArray:
        return self.design.parameters.build(x, r, u_prev, v)

    def _hold(self, u_prev: Any, failed: Step) -> FloatArray:
        """u_prev as the problem used it (the newest queued input with a delay), within the input limits."""
        resolved = self.design.resolved
        lo, hi = resolved.bounds["u"]
        du_lo, du_hi = resolved.bounds["du"]
        if "u" in resolved.stage_bounds:  # u_0's own bounds (with Nu = 1 and held moves: those of every stage)
            rows = self.design.horizon if self.control_horizon == 1 and self.design.base.problem.tail_gain is None \
                else 1
            lo, hi = (resolved.stage_bounds["u"][0][:rows].max(axis=0),
                      resolved.stage_bounds["u"][1][:rows].min(axis=0))
        if "du" in resolved.stage_bounds:
            du_lo, du_hi = resolved.stage_bounds["du"][0][0], resolved.stage_bounds["du"][1][0]
        previous = self.design.parameters.u_prev_of(failed.context, u_prev)
        return np.clip(np.clip(previous, previous + du_lo, previous + du_hi), lo, hi)

    def _fallback_predict(self, context: Any, U: FloatArray) -> Any:
        return self.design.prediction.of(None, context, U)

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """Bounds and polytopes per signal (soft where softened) and the terminal set."""
        return self.design.constraint_specs()


def _u_index(U: Any, N: int, nu: int, Nu: int) -> NDArray[np.intp]:
    """Indices into z of the planned inputs u_0..u_{N-1} (each row of U's S picks one entry of z; with an LQR
    tail, rows k >= Nu are not entries of z and repeat the indices of u_{Nu-1})."""
    S = U.S.toarray() if hasattr(U.S, "toarray") else np.asarray(U.S)
    index = np.argmax(S, axis=1).reshape(N, nu)
    index[Nu:] = index[Nu - 1]
    return index
