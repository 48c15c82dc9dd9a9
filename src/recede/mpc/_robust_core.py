"""The composed part of the robust and stochastic controllers: what each holds as ``_core``.

RobustCore   the checked design (``RobustSetup``), its ParametricQP and backend, the parameter layout, and the
             per-step pieces built on them: the argument checks, the move and the nominal plan of a QP
             solution, the ``Step`` a solve reports, and the fallback that replays the last optimal plan with
             its planned feedback ``ubar_k + K (x - xbar_k)`` (the shifted plan the recursive-feasibility proofs
             use); also the protocol pieces (cost terms, nominal constraint specs, the Export)
Plan         the per-loop record of the last optimal solve that the fallback replays (kept in ``Memory.plan``)
Call         the context of a ``Step``: the state planned at, the parameter of the cost, solve or __call__
robust_views the read-only views every robust controller exposes (``model``, ``horizon``, ``K``, ...)
core_step, core_fallback, core_summary, core_cost_terms
             the methods a controller takes as they are where it has nothing of its own

A controller subclasses ``Controller`` directly, builds its QP, stores a ``RobustCore`` as ``_core`` and
implements ``_step`` and ``_fallback`` in a few lines over it (its own move, planned move or theta where it
differs). The views are shared property objects, unpacked into each class body:
``(model, horizon, K, ...) = robust_views()`` (in the order of ``VIEW_NAMES``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._controller import ConstraintSpec, CostTerms, Export, Memory, Step
from .._validate import describe
from ..errors import DimensionError, InvalidParameterError
from ..qp import ParametricQP, QPBackend, Status, make_backend
from ..sets import feasible_set
from ._formulation import Expression, ParameterLayout
from ._robust_design import RobustSetup, nominal_expressions, rollout, state_layout

FloatArray = NDArray[np.float64]

__all__ = ["RobustCore", "Plan", "Call", "robust_views", "VIEW_NAMES", "core_step", "core_fallback", "core_summary",
           "core_cost_terms", "lazy_prediction", "tightened_spec"]

_NAN = float("nan")


class Plan:
    """The last optimal solve as the fallback replays it: its QP solution, the states seen and moves applied
    since (the plan's own first), and its nominal ``(Xbar, Ubar)`` once computed."""

    __slots__ = ("z", "states", "moves", "nominal")

    def __init__(self, z: FloatArray, x: FloatArray, u: FloatArray) -> None:
        self.z = z
        self.states: list[FloatArray] = [x.copy()]
        self.moves: list[FloatArray] = [u.copy()]
        self.nominal: tuple[FloatArray, FloatArray] | None = None


class Call(NamedTuple):
    """The context of one solve: ``x`` the state the plan is made at, ``theta`` the parameter the cost's
    theta-only terms are evaluated at, ``detail`` True for ``solve`` (False for ``__call__``)."""

    x: FloatArray
    theta: FloatArray
    detail: bool


def lazy_prediction(X: FloatArray, C: FloatArray) -> Callable[[str], FloatArray]:
    """``what -> X`` (``"X"``) or ``X C'`` (``"Y"``), computed on first access, read-only."""
    cache: dict[str, FloatArray] = {}

    def predict(what: str) -> FloatArray:
        if what not in cache:
            value = X.copy() if what == "X" else X @ C.T
            value.flags.writeable = False
            cache[what] = value
        return cache[what]

    return predict


def tightened_spec(signal: str, S: Any, nominal: Any) -> ConstraintSpec:
    """A ``"tightened"`` constraint: ``S`` is what the QP imposes, ``nominal`` the set before tightening."""
    return ConstraintSpec(signal, "tightened", set=S, nominal=nominal)


class RobustCore:
    """A robust design with its QP: the part every robust (and stochastic) controller holds as ``_core``.

    Parameters
    ----------
    setup : RobustSetup
        The checked design (model, sets, weights, gain K, horizon N).
    qp : ParametricQP
        The QP solved at each step.
    owner : str
        The controller's class name (for messages).
    keep_inaccurate : bool
        True with ``on_failure="raise"``: ``solve`` reports an INACCURATE point as it is (uncertified);
        otherwise INACCURATE counts as a failure and the fallback applies.
    solver : {"daqp", "osqp"}
        The backend; DAQP gets ``primal_tol=1e-10`` unless ``solver_options`` says otherwise.
    solver_options : mapping, optional
        Backend settings.
    free_initial : bool
        True when ``xbar_0`` is a decision variable (``z = (xbar_0, ubar_0..ubar_{N-1}, ...)``, tube MPC); else
        ``xbar_0 = x`` and ``z = (ubar_0..ubar_{N-1}, ...)``.
    feedback : bool
        True when the plan's policy is ``ubar_k + K (x_k - xbar_k)``; False for an open-loop plan (``ubar_k``).
    layout : ParameterLayout, optional
        Where x sits in theta (default: ``theta = x``).
    cost_block : int, optional
        Evaluate the theta-only cost terms on the first ``cost_block`` entries of theta only.
    """

    __slots__ = ("setup", "qp", "layout", "backend", "solver", "owner", "keep_inaccurate", "free_initial",
                 "feedback", "_calls", "_Y", "_y0", "_c0")

    def __init__(self, setup: RobustSetup, qp: ParametricQP, owner: str, *, keep_inaccurate: bool,
                 solver: str = "daqp", solver_options: Mapping[str, Any] | None = None, free_initial: bool = False,
                 feedback: bool = True, layout: ParameterLayout | None = None, cost_block: int | None = None) -> None:
        # robust sets have many nearly parallel facets: DAQP's default primal tolerance (1e-6) let rows of
        # ``x - xbar_0 in E`` slip by 5e-7; the guarantees are stated for exact feasibility
        defaults = {"primal_tol": 1e-10} if solver == "daqp" else {}
        self.backend: QPBackend = make_backend(qp, solver, {**defaults, **(solver_options or {})}, owner=owner)
        self.setup, self.qp, self.solver, self.owner = setup, qp, solver, owner
        self.layout = state_layout(setup.model.nx) if layout is None else layout
        self.keep_inaccurate, self.free_initial, self.feedback = keep_inaccurate, free_initial, feedback
        self._calls = (f"{owner}.__call__", f"{owner}.solve")
        n = cost_block
        self._Y = qp.Y if n is None else np.array(qp.Y[:n, :n])
        self._y0 = qp.y0 if n is None else np.array(qp.y0[:n])
        self._c0 = qp.c0
        for arr in (self._Y, self._y0, setup.Qt, setup.R, setup.P_total, setup.K):
            arr.flags.writeable = False

    # -- the per-step pieces ------------------------------------------------------------------------
    def call_owner(self, detail: bool) -> str:
        """``"Owner.solve"`` or ``"Owner.__call__"`` (for messages)."""
        return self._calls[detail]

    def check_call(self, owner: str, r: Any, v: Any, u_prev: Any) -> None:
        """r and v must be None (regulation, no measured disturbance); u_prev, unused, must have nu entries."""
        if r is not None or v is not None:
            raise InvalidParameterError(
                f"{owner} regulates to the origin without measured disturbances; r and v must be None.")
        nu = self.setup.B.shape[1]
        if u_prev is not None and np.shape(u_prev) != (nu,):  # unused, but a wrong size is a mistake
            raise DimensionError(f"u_prev of {owner} must have shape ({nu},); got {np.shape(u_prev)}.")

    def state(self, x: Any, owner: str) -> FloatArray:
        """x as a finite (nx,) float array."""
        n = self.setup.A.shape[0]
        xa = np.asarray(x, dtype=np.float64)
        if xa.shape != (n,):
            raise DimensionError(f"x of {owner} must have shape ({n},); got {np.shape(x)}.")
        if not np.isfinite(xa).all():
            raise InvalidParameterError(f"x of {owner} must be finite; got {describe(xa)}.")
        return xa

    def move(self, z: FloatArray, x: FloatArray) -> FloatArray:
        """The applied move of a QP solution: ``ubar_0 + K (x - xbar_0)`` (tube), or ``ubar_0``."""
        nx, nu = self.setup.B.shape
        if self.free_initial:
            return np.asarray(z[nx:nx + nu] + self.setup.K @ (x - z[:nx]))
        return z[:nu].copy()

    def nominal(self, z: FloatArray, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The nominal plan ``(Xbar (N+1, nx), Ubar (N, nu))`` of the QP solution z made at state x."""
        nx, nu = self.setup.B.shape
        N = self.setup.horizon
        start = nx if self.free_initial else 0
        Ubar = z[start:start + N * nu].reshape(N, nu).copy()
        return rollout(self.setup, z[:nx] if self.free_initial else x, Ubar), Ubar

    def plan_nominal(self, plan: Plan) -> tuple[FloatArray, FloatArray]:
        """The plan's ``(Xbar, Ubar)``, computed on first use."""
        if plan.nominal is None:
            plan.nominal = self.nominal(plan.z, plan.states[0])
        return plan.nominal

    def planned_move(self, plan: Plan, age: int, x: FloatArray) -> FloatArray:
        """The move the plan made ``age`` steps ago prescribes at x: ``ubar_age + K (x - xbar_age)`` (``ubar_age``
        for an open-loop plan), ``K x`` beyond its horizon."""
        K = self.setup.K
        if age >= self.setup.horizon:
            return np.asarray(K @ x)
        Xbar, Ubar = self.plan_nominal(plan)
        if self.feedback:
            return np.asarray(Ubar[age] + K @ (x - Xbar[age]))
        return Ubar[age].copy()

    def cost(self, objective: float, theta: FloatArray) -> float:
        """The QP objective with its theta-only terms: ``objective + 1/2 theta' Y theta + y0' theta + c0``."""
        return objective + float(0.5 * theta @ self._Y @ theta + self._y0 @ theta) + self._c0

    def step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """The whole step of a controller whose QP parameter is the state: check, solve, report."""
        owner = self._calls[detail]
        self.check_call(owner, r, v, u_prev)
        xa = self.state(x, owner)
        return self.report(self.backend.solve(xa, detail), Call(xa, xa, detail))

    def report(self, res: Any, call: Call, move: Callable[[FloatArray, FloatArray], FloatArray] | None = None
               ) -> Step:
        """The Step of a QP result: OPTIMAL with its Plan; an INACCURATE point (``solve`` with
        ``keep_inaccurate``: no plan kept, no active set); else the failure (no point)."""
        status = res.status
        detail = call.detail
        if status is Status.OPTIMAL or (status is Status.INACCURATE and self.keep_inaccurate and detail):
            u = (self.move if move is None else move)(res.z, call.x)
            plan = None
            active: tuple[int, ...] = ()
            if status is Status.OPTIMAL:
                plan = Plan(res.z, call.x, u)
                if not detail:
                    return Step.brief(status, u, None, plan, call, res.message)
                Xbar, Ubar = self.plan_nominal(plan)
                active = res.active
            else:
                Xbar, Ubar = self.nominal(res.z, call.x)
            return Step(status, u, Ubar.copy(), plan, call, res.message, res.iterations, res.solve_time,
                        self.cost(res.objective, call.theta), active, 0.0, lazy_prediction(Xbar, self.setup.C))
        return Step(status, None, None, None, call, res.message, res.iterations, res.solve_time)

    def fallback(self, failed: Step, memory: Memory,
                 planned: Callable[[Plan, int, FloatArray], FloatArray] | None = None) -> Step:
        """After a failed solve (``on_failure="fallback"``): the last optimal plan's move at the current state
        (``planned``, default ``planned_move``), its shifted nominal plan as the prediction; without a plan,
        the failure itself."""
        call: Call = failed.context
        plan: Plan | None = memory.plan
        if plan is None:
            note = f"{failed.message}; no earlier plan to fall back on" if call.detail else failed.message
            return failed._replace(message=note)
        x = call.x
        plan.states.append(x.copy())
        age = len(plan.states) - 1
        u = (self.planned_move if planned is None else planned)(plan, age, x)
        plan.moves.append(u.copy())
        note = f"{failed.message}; applied the plan made {age} step(s) ago with its feedback"
        if not call.detail:
            return Step(Status.FALLBACK, u, None, None, call, note, cause=failed.status)
        Xbar, Ubar = self.plan_nominal(plan)
        N = self.setup.horizon
        shift = min(age, N)
        Xs = np.vstack([Xbar[shift:], np.repeat(Xbar[-1:], shift, axis=0)])
        Us = np.vstack([Ubar[min(age, N - 1):], np.repeat(Ubar[-1:], min(age, N - 1), axis=0)])
        return Step(Status.FALLBACK, u, Us, None, call, note, failed.iterations, failed.solve_time, _NAN, (), 0.0,
                    lazy_prediction(Xs, self.setup.C), failed.status)

    # -- the protocol pieces ----------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms:
        """The nominal cost in DESIGN.md's form: ``Qx = Qt`` (``Qx + C' Qy C``), ``Ru = R`` and the terminal
        ``P = P_total - Qt`` (present terms only), regulating to zero."""
        s = self.setup
        P = s.P_total - s.Qt
        P.flags.writeable = False
        weights = {name: W for name, W in (("Qx", s.Qt), ("Ru", s.R), ("P", P)) if np.any(W)}
        nx, nu = s.B.shape
        return CostTerms("quadratic", weights, np.zeros(nu), np.zeros(nx))

    def nominal_specs(self, kind: str = "hard", risk: Mapping[str, float] | None = None
                      ) -> tuple[ConstraintSpec, ...]:
        """The constraints as given (``"u"``, ``"y"``, ``"x"`` bounds, then polytopes), of ``kind`` (with the
        risk of each signal for chance constraints)."""
        res = self.setup.resolved
        specs = []
        for signal in ("u", "y", "x"):
            lo, hi = res.bounds[signal]
            p = None if risk is None else risk[signal]
            if np.isfinite(lo).any() or np.isfinite(hi).any():
                specs.append(ConstraintSpec(signal, kind, lo, hi, risk=p))
            if signal in res.polytopes:
                specs.append(ConstraintSpec(signal, kind, set=res.polytopes[signal], risk=p))
        return tuple(specs)

    def u_index(self) -> NDArray[np.intp]:
        """Indices into z of the nominal inputs ``ubar_0..ubar_{N-1}``, shape (N, nu)."""
        nx, nu = self.setup.B.shape
        N = self.setup.horizon
        start = nx if self.free_initial else 0
        index = (start + np.arange(N * nu)).reshape(N, nu)
        index.flags.writeable = False
        return index

    def expressions(self) -> dict[str, Expression]:
        """The nominal predictions ``"X"`` (xbar_0..xbar_N), ``"Y"`` (``C xbar_k``) and ``"U"`` (ubar_k), stacked,
        as ``S z + T theta + c`` (theta = x)."""
        s = self.setup
        nx, nu = s.B.shape
        N, nz, nth = s.horizon, self.qp.n_variables, self.layout.size
        S0, T0 = np.zeros((nx, nz)), np.zeros((nx, nth))
        if self.free_initial:
            S0[:, :nx] = np.eye(nx)
        else:
            T0[:, self.layout.x] = np.eye(nx)
        X = nominal_expressions(s.A, s.B, N, nz, nx if self.free_initial else 0, (S0, T0))
        SX, TX = np.vstack([e.S for e in X]), np.vstack([e.T for e in X])
        CN = np.kron(np.eye(N + 1), s.C)
        SU = np.zeros((N * nu, nz))
        SU[np.arange(N * nu), self.u_index().ravel()] = 1.0
        return {"X": Expression(SX, TX, np.zeros((N + 1) * nx)),
                "Y": Expression(CN @ SX, CN @ TX, np.zeros((N + 1) * s.C.shape[0])),
                "U": Expression(SU, np.zeros((N * nu, nth)), np.zeros(N * nu))}

    def move_expression(self) -> Expression:
        """The applied move as ``u = S z + T theta + c``: ``ubar_0 + K (x - xbar_0)`` (tube) or ``ubar_0``."""
        s = self.setup
        nx, nu = s.B.shape
        nz, nth = self.qp.n_variables, self.layout.size
        S, T = np.zeros((nu, nz)), np.zeros((nu, nth))
        S[np.arange(nu), self.u_index()[0]] = 1.0
        if self.free_initial:
            S[:, :nx] -= s.K
            T[:, self.layout.x] = s.K
        return Expression(S, T, np.zeros(nu))

    def exported(self, extra: Mapping[str, Any]) -> Export:
        """The Export of a step that is this QP in ``theta = x``; ``extra`` holds ``"move"`` (the
        ``move_expression``: ``u = S z + T theta + c`` at the QP solution z), ``"K"``, ``"fallback"`` (how the
        default fallback replays the last optimal plan ``age`` steps on: ``"feedback"``,
        ``ubar_age + K (x - xbar_age)``, or ``"open_loop"``, ``ubar_age``; ``K x`` beyond the horizon) and what
        ``extra`` adds (a controller with a fallback of its own names it there)."""
        s = self.setup
        fallback = "feedback" if self.feedback else "open_loop"
        return Export(self.qp, self.layout, self.u_index(), self.expressions(), s.model, s.horizon, 0, "condensed",
                      self.solver, {"move": self.move_expression(), "K": s.K, "fallback": fallback, **extra})

    def summary(self, on_failure: str) -> str:
        """The text inside ``ClassName(...)`` of a robust controller's repr."""
        qp, model = self.qp, self.setup.model
        return (f"nx={model.nx}, nu={model.nu}, horizon={self.setup.horizon}, on_failure={on_failure!r}; "
                f"QP: {qp.n_variables} variables, {qp.n_constraints} rows")


#: The names ``robust_views()`` returns properties for, in order.
VIEW_NAMES = ("model", "horizon", "K", "disturbance", "constraint_sets", "bounds", "Qx", "Ru", "qp", "layout",
              "solver")


def _bounds(self: Any) -> dict[str, tuple[FloatArray, FloatArray]]:
    return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self._core.setup.resolved.bounds.items()}


_VIEWS: dict[str, property] = {
    "model": property(lambda self: self._core.setup.model, doc="The nominal model (a LinearSystem)."),
    "horizon": property(lambda self: self._core.setup.horizon, doc="Prediction horizon N."),
    "K": property(lambda self: self._core.setup.K,
                  doc="The feedback gain (``u = K x``), LQR of the nominal weights unless given."),
    "disturbance": property(lambda self: self._core.setup.W, doc="The disturbance set W (or law)."),
    "constraint_sets": property(lambda self: {"x": self._core.setup.X, "u": self._core.setup.U},
                                doc="The original (untightened) constraint sets ``{\"x\": X, \"u\": U}``; X holds "
                                    "the output rows too."),
    "bounds": property(_bounds, doc="The box bounds as given (``\"u\", \"du\", \"y\", \"x\"`` -> ``(lo, hi)``, "
                                    "infinite where absent)."),
    "Qx": property(lambda self: self._core.setup.Qt, doc="The nominal state weight ``Qt = Qx + C' Qy C``."),
    "Ru": property(lambda self: self._core.setup.R, doc="The nominal input weight R."),
    "qp": property(lambda self: self._core.qp, doc="The ParametricQP solved at each step."),
    "layout": property(lambda self: self._core.layout, doc="Where x sits in the QP's parameter theta."),
    "solver": property(lambda self: self._core.solver, doc="The QP backend's name."),
}


def robust_views() -> tuple[property, ...]:
    """The shared read-only views of a robust controller holding ``_core``, in the order of ``VIEW_NAMES``."""
    return tuple(_VIEWS[name] for name in VIEW_NAMES)


# the methods a robust controller takes as they are where it has nothing of its own (``_step = core_step``
# in its class body): the step, the fallback replaying the plan with its feedback, the repr's summary, the cost
def core_step(self: Any, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
    """One solve of ``self._core``'s QP at ``x``."""
    return self._core.step(x, r, u_prev, v, detail)


def core_fallback(self: Any, failed: Step, u_prev: Any) -> Step:
    """The last optimal plan replayed with its feedback (``RobustCore.fallback``)."""
    return self._core.fallback(failed, self._memory)


def core_summary(self: Any) -> str:
    """The text inside ``ClassName(...)`` of the repr."""
    return self._core.summary(self.on_failure)


def core_export(self: Any) -> Export:
    """The QP in ``theta = x``; ``extra["move"]`` maps its solution z to the move, ``extra["controller"]`` is
    the controller."""
    return self._core.exported({"controller": self})


def core_feasible_set(self: Any, region: Any = None) -> Any:
    """The states where the QP is feasible (an exact projection, ``recede.sets.feasible_set``)."""
    return feasible_set(self, region)


def tube_constraint_specs(self: Any) -> tuple[ConstraintSpec, ...]:
    """X and U as given ("hard"), the tightened state and input sets ``tightened_state_set`` and
    ``tightened_input_set`` ("tightened"), the terminal set on xbar_N ("hard")."""
    s = self._core.setup
    return self._core.nominal_specs() + (
        tightened_spec("x", self.tightened_state_set, s.X), tightened_spec("u", self.tightened_input_set, s.U),
        ConstraintSpec("x_N", "hard", set=self.terminal_set))


def core_cost_terms(self: Any) -> CostTerms:
    """The stage weights of the nominal cost: ``Qx = Qt``, ``Ru = R``, the terminal ``P``, in DESIGN.md's form on
    the nominal (or, for a stochastic controller, the mean) plan; a learned model moves the predictions, not
    the weights. A closed loop is judged by this stage cost."""
    return self._core.cost_terms()
