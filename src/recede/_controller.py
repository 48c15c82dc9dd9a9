"""The controller contract: one base class, one result type, one failure policy, one per-loop memory.

Controller     the base of every controller: constructor arguments recorded once (``replace``, pickling,
               ``params``), immutability, sizes from the model, ``solve`` and ``__call__`` over one
               ``_step`` hook, the failure policy, the per-loop memory and ``reset()``
Solution       the frozen result of ``ctrl.solve(x)``
Step           what a controller's ``_step`` returns to the base
Memory         the per-loop state every controller keeps (the last optimal plan and its age)
FailurePolicy  what happens when a solve fails: ``"raise"``, or ``"fallback"`` to the shifted last plan
Signals, CostTerms, ConstraintSpec, Export
               the protocol the upper layers (sim, codegen, cli, analysis) read instead of a class

A controller subclasses ``Controller`` directly (no deeper hierarchy), stores its fields with ``_set``,
implements ``_step(x, r, u_prev, v, detail)``, and describes itself through the protocol methods.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._frozen import Frozen, rebuild, view
from ._validate import as_choice, reject_unknown_keywords
from .errors import InfeasibleError, InvalidParameterError, SolverError
from .qp import Status

FloatArray = NDArray[np.float64]

__all__ = ["Controller", "Solution", "Step", "Memory", "FailurePolicy", "Signals", "CostTerms", "ConstraintSpec",
           "Export", "is_controller", "rebuild"]

_NAN = float("nan")
_OPTIMAL = Status.OPTIMAL


# -- the result of a solve ------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Solution:
    """Result of ``controller.solve(x, ...)``.

    Attributes
    ----------
    u : ndarray (nu,)
        The move to apply now. For INACCURATE, the solver's last point (finite, not certified; ``ctrl(x)``
        treats it as a failure); NaN-filled for the other failures.
    U : ndarray (N, nu)
        Planned inputs u_0..u_{N-1} (held after the control horizon).
    X : ndarray (N+1, nx)
        Predicted states x_0..x_N of the controller's model (x_0 is x, or x(t+d) with input delay d).
    Y : ndarray (N+1, ny)
        Predicted outputs y_0..y_N.
    cost : float
        DESIGN.md's objective at the plan (NaN unless ``usable`` or INACCURATE).
    status : Status
        OPTIMAL (the requested tolerance is met), INACCURATE, FALLBACK (``cause`` says why) or the failure.
    iterations : int
        Solver iterations.
    solve_time : float
        Wall time of the solve in seconds.
    active_set : tuple of int
        Active constraints: ``i < n_variables`` is a simple bound of z_i, larger indices are QP rows.
    slack : float
        The soft-constraint slack eps (0.0 without soft constraints).
    message : str
        The solver's own word on the outcome.
    cause : Status or None
        For FALLBACK, the status of the failed solve.
    """

    # __slots__ written out: dataclass(slots=True) breaks frozen __setattr__ on Python 3.11
    __slots__ = ("u", "U", "cost", "status", "iterations", "solve_time", "active_set", "slack", "message",
                 "cause", "_predict")
    u: FloatArray
    U: FloatArray
    cost: float
    status: Status
    iterations: int
    solve_time: float
    active_set: tuple[int, ...]
    slack: float
    message: str
    cause: Status | None
    _predict: Any

    @property
    def X(self) -> FloatArray:
        """Predicted states x_0..x_N, shape (N+1, nx)."""
        return self._predict("X")

    @property
    def Y(self) -> FloatArray:
        """Predicted outputs y_0..y_N, shape (N+1, ny)."""
        return self._predict("Y")

    @property
    def ok(self) -> bool:
        """True when the solve reached OPTIMAL."""
        return self.status is Status.OPTIMAL

    @property
    def usable(self) -> bool:
        """True when ``u`` is a valid move (OPTIMAL or FALLBACK)."""
        return self.status is Status.OPTIMAL or self.status is Status.FALLBACK

    def raise_for_status(self) -> Solution:
        """Return self if OPTIMAL; raise InfeasibleError or SolverError otherwise."""
        if self.status is Status.OPTIMAL:
            return self
        reason = self.cause if self.status is Status.FALLBACK else self.status
        text = f"solve ended with status {self.status.name}"
        if self.status is Status.FALLBACK and reason is not None:
            text += f" (after {reason.name})"
        text += f": {self.message}"
        if reason is Status.INFEASIBLE:
            raise InfeasibleError(
                text + ". The state may lie outside the feasible set; soften output or state "
                "constraints (Constraints(soft={'y': rho})) or use on_failure='fallback'."
            )
        raise SolverError(text + ".")

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(status={self.status.name}, u={np.array2string(self.u, precision=4)}, "
                f"cost={self.cost:.6g}, iterations={self.iterations}, solve_time={self.solve_time:.2e} s)")


class Step(NamedTuple):
    """One solve as a controller's ``_step`` reports it to the base (cheap to build on the per-step path).

    ``u`` and ``U`` are the move and the plan when the solve gave a point (OPTIMAL or INACCURATE), else
    None. ``plan`` is what the memory keeps from an OPTIMAL step for the fallback policy (default: ``U``).
    ``context`` is the controller's own per-call data (its parameter vector, say) that its fallback and
    predictions need. With ``detail=False`` only ``status``, ``u``, ``plan``, ``context`` and ``message``
    need be set: the base then builds no Solution.
    """

    status: Status
    u: FloatArray | None
    U: FloatArray | None = None
    plan: Any = None
    context: Any = None
    message: str = ""
    iterations: int = 0
    solve_time: float = 0.0
    cost: float = _NAN
    active_set: tuple[int, ...] = ()
    slack: float = 0.0
    predict: Callable[[str], FloatArray] | None = None
    cause: Status | None = None
    extra: Mapping[str, Any] | None = None  # the fields of a Solution subclass (``solution_type``)

    @classmethod
    def brief(cls, status: Status, u: FloatArray | None, U: FloatArray | None, plan: Any, context: Any,
              message: str) -> Step:
        """A step with only what ``__call__`` needs (built without the keyword machinery: the hot path)."""
        return tuple.__new__(cls, (status, u, U, plan, context, message, 0, 0.0, _NAN, (), 0.0, None, None, None))


# -- per-loop memory and the failure policy ------------------------------------------------------------
class Memory:
    """Per-loop state: the plan of the last OPTIMAL solve and the number of solves since.

    A controller with more per-loop state (an estimate, a warm start, a table of regions) subclasses this,
    adds slots, and extends ``reset``; ``Controller.reset()`` calls it between closed loops.
    """

    __slots__ = ("plan", "age")

    def __init__(self) -> None:
        self.plan: Any = None
        self.age = 0
        self.reset()

    def reset(self) -> None:
        """Forget everything a closed loop left (as at construction)."""
        self.plan = None
        self.age = 0


class FailurePolicy:
    """What a failed solve leads to: ``"raise"`` (``solve`` reports it, ``ctrl(x)`` raises), or ``"fallback"``
    (the controller's ``_fallback`` move, by default the next move of the last optimal plan, with status
    FALLBACK and the failed status in ``cause``)."""

    __slots__ = ("mode",)
    MODES: ClassVar[tuple[str, ...]] = ("raise", "fallback")

    def __init__(self, mode: str, owner: str) -> None:
        self.mode = as_choice(mode, "on_failure", owner=owner, choices=self.MODES)

    def __repr__(self) -> str:
        return f"FailurePolicy({self.mode!r})"

    def settle(self, ctrl: Controller, step: Step, u_prev: Any) -> Step:
        """The step to report: OPTIMAL ones are remembered; a failure stays, or becomes the fallback."""
        memory = ctrl._memory
        if step.status is Status.OPTIMAL:
            memory.plan, memory.age = step.plan if step.plan is not None else step.U, 0
            return step
        if self.mode == "raise" or step.status is Status.FALLBACK:  # (an inner part already fell back)
            return step
        memory.age += 1
        return ctrl._fallback(step, u_prev)


# -- the protocol the upper layers read --------------------------------------------------------------
@dataclass(frozen=True)
class Signals:
    """Names of a controller's signals and the unit of its time axis.

    ``names`` maps ``"x"``, ``"u"``, ``"y"``, ``"v"`` to a tuple of channel names; ``time_unit`` is the unit
    of ``dt`` (``"s"`` unless the model says otherwise, e.g. ``"h"`` for the bioreactor).
    """

    names: Mapping[str, tuple[str, ...]]
    dt: float
    time_unit: str = "s"


@dataclass(frozen=True)
class CostTerms:
    """The cost a controller optimises, as upper layers may evaluate it on a closed loop.

    ``kind`` is ``"quadratic"`` (DESIGN.md's form: ``weights`` holds ``Qy``, ``Qx``, ``Ru``, ``Rdu`` and the
    terminal ``P``, each (n, n); absent terms are left out), ``"1-norm"`` or ``"inf-norm"`` (the same
    matrices used inside the norms). ``u_ref`` and ``x_ref`` are the targets of the ``Ru`` and ``Qx`` terms.
    """

    kind: str
    weights: Mapping[str, FloatArray]
    u_ref: FloatArray | None = None
    x_ref: FloatArray | None = None


@dataclass(frozen=True)
class ConstraintSpec:
    """One constraint a controller imposes: on ``signal`` (``"u"``, ``"du"``, ``"y"``, ``"x"``), of ``kind``
    ``"hard"``, ``"soft"``, ``"chance"`` or ``"tightened"``, as bounds ``(lo, hi)`` (infinite where absent)
    and/or a set (a Polytope). ``risk`` is the allowed violation probability of a chance constraint;
    ``nominal`` is the set before tightening, for a tightened one."""

    signal: str
    kind: str
    lo: FloatArray | None = None
    hi: FloatArray | None = None
    set: Any = None
    risk: float | None = None
    nominal: Any = None


@dataclass(frozen=True)
class Export:
    """A controller's parametric problem, for code generation, analysis and feasible sets.

    ``qp`` is the ParametricQP solved at every step; ``layout`` says where ``x``, ``r``, ``u_prev`` and ``v``
    sit in theta; ``u_index`` (N, nu) indexes the planned inputs in z; ``expressions`` maps ``"X"``, ``"Y"``,
    ``"U"`` to the affine predictions ``S z + T theta + c``; ``model``, ``horizon``, ``input_delay``,
    ``formulation``, ``solver`` and ``extra`` (a controller's own pieces: an observer, a law) complete it.
    """

    qp: Any
    layout: Any
    u_index: NDArray[np.intp]
    expressions: Mapping[str, Any]
    model: Any
    horizon: int
    input_delay: int = 0
    formulation: str = "condensed"
    solver: str = "daqp"
    extra: Mapping[str, Any] = field(default_factory=dict)


# -- the base class --------------------------------------------------------------------------------------
class Controller(Frozen):
    """The base of every controller; see the module docstring for what a subclass provides.

    Every controller is an immutable callable: ``u = ctrl(x, r=..., u_prev=..., v=...)``, and
    ``ctrl.solve(x, ...)`` returns a :class:`Solution`. ``replace(**changes)`` builds a new controller from
    the recorded constructor arguments; ``reset()`` forgets what a closed loop left (the fallback plan,
    estimates, warm starts of the controller's own). Pickling sends the constructor arguments.
    """

    __slots__ = ("_memory", "_policy")
    _memory: Memory
    _policy: FailurePolicy

    #: True when ``solve`` takes measured outputs y instead of the state (``simulate`` reads this).
    measures_outputs: ClassVar[bool] = False
    #: The Solution type ``solve`` returns (a subclass adds fields, filled from ``Step.extra``).
    solution_type: ClassVar[type[Solution]] = Solution
    #: Attributes that hold inner controllers or estimators, reset with this controller.
    _parts: ClassVar[tuple[str, ...]] = ()
    _immutable: ClassVar[str] = "{cls} is immutable; use ctrl.replace(...) for a changed design."

    # -- construction (Frozen records the arguments in ``_params``) -------------------------------
    def _begin(self, params: dict[str, Any]) -> None:
        model = params.get("model")
        if model is not None and not hasattr(model, "step") and hasattr(model, "dt"):
            from .systems import as_linear_system, is_control_model

            if is_control_model(model):  # recorded as the LinearSystem it is read as (pickling, replace)
                params["model"] = as_linear_system(model, "model", type(self).__name__)
        if "on_failure" in params:  # validated before the body runs
            object.__setattr__(self, "_policy", FailurePolicy(params["on_failure"], type(self).__name__))

    def _end(self) -> None:
        if not hasattr(self, "_policy"):
            object.__setattr__(self, "_policy", FailurePolicy("raise", type(self).__name__))
        object.__setattr__(self, "_memory", self._new_memory())

    def _new_memory(self) -> Memory:
        """A fresh per-loop memory (a subclass with more state returns its own Memory subclass)."""
        return Memory()

    @property
    def params(self) -> dict[str, Any]:
        """The constructor arguments, as given (a copy)."""
        return dict(self._arguments())

    def reset(self) -> None:
        """Forget the per-loop state (the fallback plan, estimates): as a new controller, but keeping the
        solver's workspace, which only warm-starts the next solve."""
        self._memory.reset()
        for name in self._parts:
            part = getattr(self, name)
            if hasattr(part, "reset"):
                part.reset()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._summary()})"

    def _summary(self) -> str:
        return f"nx={self.nx}, nu={self.nu}, ny={self.ny}"

    # -- sizes (from the model, unless a controller says otherwise) --------------------------------
    @property
    def nx(self) -> int:
        """Length of the state ``solve`` expects."""
        return int(getattr(self, "model").nx)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(getattr(self, "model").nu)

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(getattr(self, "model").ny)

    @property
    def nv(self) -> int:
        """Number of measured disturbances."""
        return int(getattr(getattr(self, "model"), "nv", 0))

    @property
    def dt(self) -> float:
        """Sample time in seconds."""
        return float(getattr(self, "model").dt)

    on_failure: str = view("_policy.mode", "The failure policy: ``\"raise\"`` or ``\"fallback\"``.")

    # -- the per-step path ------------------------------------------------------------------------
    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> Solution:
        """Solve at ``x`` (a state, or measured outputs when ``measures_outputs``); never raises for a failed
        solve: the Solution's ``status`` says what happened.

        Parameters
        ----------
        x : array_like
            The measured state (or outputs).
        r : array_like, optional
            Output reference, held or a preview (see the controller's docstring).
        u_prev : array_like, optional
            The input applied at the previous step.
        v : array_like, optional
            Measured disturbance, held or a preview.

        Returns
        -------
        Solution
        """
        if unknown:
            reject_unknown_keywords(f"{type(self).__name__}.solve", unknown, ("x", "r", "u_prev", "v"))
        step = self._policy.settle(self, self._step(x, r, u_prev, v, True), u_prev)
        return self._solution(step)

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> FloatArray:
        """The move to apply at ``x``: ``solve(x, ...).u``, checked.

        Parameters
        ----------
        x, r, u_prev, v : array_like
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
            reject_unknown_keywords(f"{type(self).__name__}.__call__", unknown, ("x", "r", "u_prev", "v"))
        return self._checked_move(self._step(x, r, u_prev, v, False), u_prev)

    def _checked_move(self, step: Step, u_prev: Any) -> FloatArray:
        """The move ``__call__`` returns for a ``_step``: its own when OPTIMAL, else what the failure policy
        makes of it (the fallback's move, or the error)."""
        if step[0] is _OPTIMAL:  # the policy's bookkeeping of an optimal step, inlined on the hot path
            memory = self._memory
            memory.plan = step[3] if step[3] is not None else step[2]
            memory.age = 0
            return step[1]  # type: ignore[return-value]  # an OPTIMAL step always has its move
        step = self._policy.settle(self, step, u_prev)
        if step.status is Status.FALLBACK and step.u is not None:
            return step.u
        self._solution(step).raise_for_status()
        raise AssertionError("unreachable")  # pragma: no cover

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """One solve: check the arguments, solve, report. ``detail=False`` may skip the cost, the active set and
        the predictions (``__call__`` needs only the move)."""
        raise NotImplementedError  # pragma: no cover

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        """The FALLBACK step after ``failed`` (the memory's ``age`` already counts it): the next move of the
        last optimal plan (an (N, nu) array), or u_prev held within the input limits when there is none."""
        memory = self._memory
        plan = memory.plan
        if plan is not None:
            N = plan.shape[0]
            shift = min(memory.age, N - 1)
            U = np.vstack([plan[shift:], np.repeat(plan[-1:], shift, axis=0)])
            note = f"{failed.message}; applied move {memory.age} of the plan made {memory.age} step(s) ago"
        else:
            hold = self._hold(u_prev, failed)
            U = np.repeat(hold[None, :], self._plan_rows(), axis=0)
            note = f"{failed.message}; no earlier plan, so held u_prev projected onto the input bounds"
        U.flags.writeable = False
        return Step(Status.FALLBACK, U[0].copy(), U, None, failed.context, note, failed.iterations,
                    failed.solve_time, _NAN, (), _NAN, self._fallback_predict(failed.context, U), failed.status)

    def _hold(self, u_prev: Any, failed: Step) -> FloatArray:
        """u_prev (zeros when omitted) projected onto the input-increment and input bounds."""
        nu = self.nu
        u = np.zeros(nu) if u_prev is None else np.asarray(u_prev, dtype=np.float64).reshape(nu)
        lo, hi = np.full(nu, -np.inf), np.full(nu, np.inf)
        du_lo, du_hi = np.full(nu, -np.inf), np.full(nu, np.inf)
        for spec in self.constraint_specs():
            if spec.signal == "u" and spec.lo is not None and spec.hi is not None:
                lo, hi = np.maximum(lo, spec.lo), np.minimum(hi, spec.hi)
            if spec.signal == "du" and spec.lo is not None and spec.hi is not None:
                du_lo, du_hi = np.maximum(du_lo, spec.lo), np.minimum(du_hi, spec.hi)
        return np.clip(np.clip(u, u + du_lo, u + du_hi), lo, hi)

    def _plan_rows(self) -> int:
        return max(int(getattr(self, "horizon", 1)), 1)

    def _fallback_predict(self, context: Any, U: FloatArray) -> Callable[[str], FloatArray] | None:
        """Predictions of a fallback plan (None: NaN-filled)."""
        return None

    def _solution(self, step: Step) -> Solution:
        """The Solution of a step (NaN-filled where the solve gave no point)."""
        N, nu = self._plan_rows(), self.nu
        u = step.u if step.u is not None else np.full(nu, _NAN)
        U = step.U if step.U is not None else np.full((N, nu), _NAN)
        U.flags.writeable = False
        predict = step.predict if step.predict is not None else _nan_prediction(N, self.nx, self.ny)
        args = (u, U, step.cost, step.status, step.iterations, step.solve_time, step.active_set, step.slack,
                step.message, step.cause, predict)
        extra = step.extra or {}
        return self.solution_type(*args, **extra)

    # -- the protocol -------------------------------------------------------------------------------
    @property
    def signals(self) -> Signals:
        """The names of the controller's signals and the unit of time."""
        model = getattr(self, "model", None)
        names = dict(getattr(model, "names", {}) or {})
        return Signals(names, self.dt, str(getattr(model, "time_unit", "s")))

    def cost_terms(self) -> CostTerms | None:
        """The cost the controller optimises (None when it is not of DESIGN.md's forms: no closed-loop
        cost can then be computed with its weights)."""
        return None

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """The constraints the controller imposes, each with its kind."""
        return ()

    def export(self) -> Export:
        """The parametric problem solved at each step (for code generation, analysis, feasible sets)."""
        raise InvalidParameterError(f"{type(self).__name__} has no parametric QP to export.")


def _nan_prediction(N: int, nx: int, ny: int) -> Callable[[str], FloatArray]:
    def predict(what: str) -> FloatArray:
        value = np.full((N + 1, nx if what == "X" else ny), _NAN)
        value.flags.writeable = False
        return value
    return predict


def is_controller(obj: Any) -> bool:
    """True for an instance of a recede controller."""
    return isinstance(obj, Controller)
