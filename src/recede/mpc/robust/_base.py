"""The base of the robust state-feedback MPC controllers: per-step path, failure policy, shared views.

A subclass builds its QP (parameter ``theta = x``) once, calls ``_settle`` and implements ``_move`` (the
applied move from the QP solution), ``_nominal`` (the nominal plan, computed only when asked for) and
``certificate``. The fallback for a failed solve replays the last optimal plan with its own feedback
(``_planned_move``), which keeps the robust guarantees: the shifted plan is what the recursive-feasibility
proofs use.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._validate import as_choice, describe
from ...errors import DimensionError, InvalidParameterError
from ...qp import ParametricQP, QPBackend, Status, make_backend
from ...sets import Polytope, feasible_set
from .._predictive import rebuild_controller, reject_keywords
from ._design import RobustCertificate, RobustSetup, solution, state_layout
from .._solution import Solution

FloatArray = NDArray[np.float64]

__all__ = ["RobustController"]


class _Plan:
    """Mutable per-loop memory: the last optimal plan and what happened since (for the fallback)."""

    __slots__ = ("z", "states", "moves", "nominal")

    def __init__(self) -> None:
        self.z: FloatArray | None = None      # QP solution of the last optimal solve
        self.states: list[FloatArray] = []    # states seen since (the plan's own first)
        self.moves: list[FloatArray] = []     # moves applied since
        self.nominal: tuple[FloatArray, FloatArray] | None = None  # its (Xbar, Ubar), computed when needed


class RobustController:
    """Shared machinery of the robust controllers (immutable; solver memory aside)."""

    __slots__ = ("_args", "_setup", "on_failure", "solver", "qp", "layout", "_backend", "_plan", "_Y", "_y0", "_c0")
    _loop_state: tuple[str, ...] = ("_plan",)  # per-loop state, reset between Monte Carlo runs
    _args: dict[str, Any]
    _setup: RobustSetup
    on_failure: str
    solver: str
    qp: ParametricQP
    layout: Any
    _backend: QPBackend
    _plan: _Plan
    _Y: FloatArray
    _y0: FloatArray
    _c0: float

    def _settle(self, args: dict[str, Any], setup: RobustSetup, qp: ParametricQP, on_failure: Any,
                solver_options: Mapping[str, Any] | None, owner: str, solver: str = "daqp", **extra: Any) -> None:
        as_choice(on_failure, "on_failure", owner=owner, choices=("raise", "fallback"))
        # robust sets have many nearly parallel facets: DAQP's default primal tolerance (1e-6) let rows of
        # ``x - xbar_0 in E`` slip by 5e-7; the guarantees are stated for exact feasibility
        defaults = {"primal_tol": 1e-10} if solver == "daqp" else {}
        backend = make_backend(qp, solver, {**defaults, **(solver_options or {})}, owner=owner)
        fields = dict(_args=args, _setup=setup, on_failure=on_failure, solver=solver, qp=qp,
                      layout=state_layout(setup.model.nx),
                      _backend=backend, _plan=_Plan(), _Y=qp.Y, _y0=qp.y0, _c0=qp.c0, **extra)
        for name, value in fields.items():
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            object.__setattr__(self, name, value)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; use ctrl.replace(...) for a changed design.")

    def __reduce__(self) -> tuple[Any, ...]:
        return rebuild_controller, (type(self), self._args)

    # -- views ------------------------------------------------------------------------------------
    @property
    def model(self) -> Any:
        """The nominal model (a LinearSystem)."""
        return self._setup.model

    @property
    def horizon(self) -> int:
        """Prediction horizon N."""
        return self._setup.horizon

    @property
    def K(self) -> FloatArray:
        """The feedback gain (``u = K x``), LQR of the nominal weights unless given."""
        return self._setup.K

    @property
    def disturbance(self) -> Any:
        """The disturbance set W."""
        return self._setup.W

    @property
    def constraint_sets(self) -> dict[str, Polytope]:
        """The original (untightened) constraint sets ``{"x": X, "u": U}``; X holds the output rows too."""
        return {"x": self._setup.X, "u": self._setup.U}

    @property
    def bounds(self) -> dict[str, tuple[FloatArray, FloatArray]]:
        """The box bounds as given (``"u", "du", "y", "x"`` -> ``(lo, hi)``, infinite where absent)."""
        return {k: (lo.copy(), hi.copy()) for k, (lo, hi) in self._setup.resolved.bounds.items()}

    @property
    def nx(self) -> int:
        """Number of states."""
        return int(self._setup.model.nx)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return int(self._setup.model.nu)

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return int(self._setup.model.ny)

    @property
    def nv(self) -> int:
        """Measured disturbances: none."""
        return 0

    @property
    def dt(self) -> float:
        """Sample time in seconds."""
        return float(self._setup.model.dt)

    @property
    def Qx(self) -> FloatArray:
        """The nominal state weight ``Qt = Qx + C' Qy C``."""
        return self._setup.Qt

    @property
    def Ru(self) -> FloatArray:
        """The nominal input weight R."""
        return self._setup.R

    def replace(self, **changes: Any) -> Any:
        """A new controller with some constructor arguments changed (fresh solver state)."""
        return type(self)(**{**self._args, **changes})

    def feasible_set(self, region: Any = None) -> Polytope:
        """The states where the robust QP is feasible (exact projection, ``recede.sets.feasible_set``)."""
        return feasible_set(self, region)

    def certificate(self) -> RobustCertificate:  # pragma: no cover - every subclass overrides
        """LP checks of the design's invariance and tightening conditions."""
        raise NotImplementedError

    # -- per-step path ----------------------------------------------------------------------------
    def _solve_qp(self, x: FloatArray, full: bool) -> tuple[Any, FloatArray]:
        """The QP result at state x and the parameter vector it was solved for (``theta = x`` here)."""
        return (self._backend.solve(x) if full else self._backend.solve(x, False)), x

    def _move(self, z: FloatArray, x: FloatArray) -> FloatArray:
        """The move to apply at state x from the QP solution z."""
        raise NotImplementedError  # pragma: no cover

    def _nominal(self, z: FloatArray, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The nominal plan ``(Xbar (N+1, nx), Ubar (N, nu))`` of the QP solution z at state x."""
        raise NotImplementedError  # pragma: no cover

    def _plan_nominal(self, plan: _Plan) -> tuple[FloatArray, FloatArray]:
        if plan.nominal is None:
            assert plan.z is not None
            plan.nominal = self._nominal(plan.z, plan.states[0])
        return plan.nominal

    def _planned_move(self, plan: _Plan, age: int, x: FloatArray) -> FloatArray:
        """The move the plan made ``age`` steps ago prescribes at x (its planned feedback)."""
        if age >= self.horizon:
            return np.asarray(self.K @ x)
        Xbar, Ubar = self._plan_nominal(plan)
        return np.asarray(Ubar[age] + self.K @ (x - Xbar[age]))

    def _state(self, x: Any, owner: str) -> FloatArray:
        n = self.nx
        xa = np.asarray(x, dtype=np.float64)
        if xa.shape != (n,):
            raise DimensionError(f"x of {owner} must have shape ({n},); got {np.shape(x)}.")
        if not np.isfinite(xa).all():
            raise InvalidParameterError(f"x of {owner} must be finite; got {describe(xa)}.")
        return xa

    def _remember(self, z: FloatArray, x: FloatArray, u: FloatArray) -> None:
        plan = self._plan
        plan.z, plan.nominal = z, None
        plan.states, plan.moves = [x.copy()], [u.copy()]

    def _fallback(self, x: FloatArray) -> FloatArray | None:
        """The planned move at x after a failed solve (None without a plan or with on_failure="raise")."""
        plan = self._plan
        if self.on_failure == "raise" or plan.z is None:
            return None
        plan.states.append(x.copy())
        u = self._planned_move(plan, len(plan.states) - 1, x)
        plan.moves.append(u.copy())
        return u

    def _check_call(self, owner: str, r: Any, v: Any, unknown: dict[str, Any], u_prev: Any = None) -> None:
        if unknown:
            reject_keywords(owner, unknown)
        if r is not None or v is not None:
            raise InvalidParameterError(
                f"{owner} regulates to the origin without measured disturbances; r and v must be None.")
        if u_prev is not None and np.shape(u_prev) != (self.nu,):  # unused, but a wrong size is a mistake
            raise DimensionError(f"u_prev of {owner} must have shape ({self.nu},); got {np.shape(u_prev)}.")

    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> Solution:
        """Solve the robust problem at state ``x``; never raises for infeasibility (see ``status``).

        Parameters
        ----------
        x : array_like, shape (nx,)
            The measured state.
        r, v : None
            Not used (regulation to the origin, no measured disturbance); must be None.
        u_prev : array_like, optional
            Accepted and ignored (no input-increment terms).

        Returns
        -------
        Solution
            ``u`` is the move to apply; ``X``, ``Y``, ``U`` are the nominal plan ``xbar``, ``C xbar``, ``ubar``.
        """
        owner = f"{type(self).__name__}.solve"
        self._check_call(owner, r, v, unknown, u_prev)
        theta = self._state(x, owner)
        res, p = self._solve_qp(theta, True)
        C, N, nu = self._setup.C, self.horizon, self.nu
        if res.status is Status.OPTIMAL:
            u = self._move(res.z, theta)
            self._remember(res.z, theta, u)
            Xbar, Ubar = self._plan_nominal(self._plan)
            cost = res.objective + float(0.5 * p @ self._Y @ p + self._y0 @ p) + self._c0
            return solution(u, Ubar.copy(), cost, Status.OPTIMAL, res.iterations, res.solve_time, res.active,
                            res.message, None, lambda what: Xbar.copy() if what == "X" else Xbar @ C.T)
        if res.status is Status.INACCURATE and self.on_failure == "raise":  # its point, uncertified
            u = self._move(res.z, theta)
            Xi, Ui = self._nominal(res.z, theta)
            cost = res.objective + float(0.5 * p @ self._Y @ p + self._y0 @ p) + self._c0
            return solution(u, Ui.copy(), cost, res.status, res.iterations, res.solve_time, (), res.message, None,
                            lambda what: Xi.copy() if what == "X" else Xi @ C.T)
        u_fb = self._fallback(theta)
        if u_fb is None:
            note = res.message if self.on_failure == "raise" else f"{res.message}; no earlier plan to fall back on"
            return solution(np.full(nu, np.nan), np.full((N, nu), np.nan), float("nan"), res.status, res.iterations,
                            res.solve_time, (), note, None,
                            lambda what: np.full((N + 1, self.nx if what == "X" else self.ny), np.nan))
        age = len(self._plan.states) - 1
        Xbar, Ubar = self._plan_nominal(self._plan)
        shift = min(age, N)
        Xs = np.vstack([Xbar[shift:], np.repeat(Xbar[-1:], shift, axis=0)])
        Us = np.vstack([Ubar[min(age, N - 1):], np.repeat(Ubar[-1:], min(age, N - 1), axis=0)])
        return solution(u_fb, Us, float("nan"), Status.FALLBACK, res.iterations, res.solve_time, (),
                        f"{res.message}; applied the plan made {age} step(s) ago with its feedback", res.status,
                        lambda what: Xs.copy() if what == "X" else Xs @ C.T)

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None, **unknown: Any) -> FloatArray:
        """The move to apply at ``x`` (``solve(x).u`` without building the Solution).

        Raises InfeasibleError or SolverError unless the solve succeeded or the fallback applied.
        """
        owner = f"{type(self).__name__}.__call__"
        self._check_call(owner, r, v, unknown, u_prev)
        theta = self._state(x, owner)
        res, _ = self._solve_qp(theta, False)
        if res.status is Status.OPTIMAL:
            u = self._move(res.z, theta)
            self._remember(res.z, theta, u)
            return u
        u_fb = self._fallback(theta)
        if u_fb is not None:
            return u_fb
        return self.solve_failed(res)

    def solve_failed(self, res: Any) -> Any:
        """Raise the error a failed solve ``res`` stands for (InfeasibleError or SolverError)."""
        N, nu = self.horizon, self.nu
        sol = solution(np.full(nu, np.nan), np.full((N, nu), np.nan), float("nan"), res.status, res.iterations,
                       res.solve_time, (), res.message, None, lambda what: np.zeros((0, 0)))
        sol.raise_for_status()
        raise AssertionError("unreachable")  # pragma: no cover

    def __repr__(self) -> str:
        qp = self.qp
        return (f"{type(self).__name__}(nx={self.nx}, nu={self.nu}, horizon={self.horizon}, "
                f"on_failure={self.on_failure!r}; QP: {qp.n_variables} variables, {qp.n_constraints} rows)")
