"""ScenarioMPC: scenario-based MPC (Calafiore and Campi 2006; Campi and Garatti 2008 for the count).

At every solve, S disturbance sequences are drawn and the plan must satisfy every constraint of the horizon
under every one of them; S comes from the violation level and confidence asked for.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import binom

from ..._controller import ConstraintSpec, Controller, Export
from ..._validate import as_choice, as_float, as_int
from ...errors import InvalidParameterError
from ...sets import Polytope
from ...systems import LinearSystem
from .._constraints import Constraints
from ._distributions import Empirical, Gaussian
from .._formulation import Expression, ParameterLayout, QPBuilder
from .._robust_core import RobustCore, core_cost_terms, core_fallback, core_feasible_set, core_step, robust_views
from .._robust_design import RobustCertificate, RobustSetup, inclusion_check, nominal_expressions
from ._stochastic import resolve_stochastic, risk_levels
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["ScenarioMPC", "scenario_count", "scenario_confidence"]


def scenario_confidence(scenarios: int, risk: float, decisions: int) -> float:
    """``1 - sum_{i<d} C(S, i) risk^i (1 - risk)^(S - i)``: the confidence S scenarios give (Campi-Garatti)."""
    return float(1.0 - binom.cdf(decisions - 1, scenarios, risk))


def scenario_count(risk: float, confidence: float, decisions: int) -> int:
    """The smallest number of scenarios S with ``sum_{i=0}^{d-1} C(S, i) eps^i (1 - eps)^(S - i) <= 1 - confidence``.

    Campi and Garatti (2008): the solution of a convex scenario program with d decision variables and S
    i.i.d. scenarios violates the chance constraint by more than ``eps = risk`` with probability at most
    that binomial tail. For d = 1 it is ``(1 - eps)^S``, so ``S = ceil(ln(1 - confidence) / ln(1 - eps))``;
    ``S = ceil((2 / eps) (ln(1 / (1 - confidence)) + d))`` always suffices (found by bisection below it).

    Parameters
    ----------
    risk : float
        The violation level eps, in (0, 1).
    confidence : float
        ``1 - beta``, in (0, 1).
    decisions : int
        The number d >= 1 of decision variables of the scenario program.

    Returns
    -------
    int
        S.
    """
    owner = "scenario_count"
    eps = as_float(risk, "risk", owner=owner, minimum=0.0, strict=True)
    level = as_float(confidence, "confidence", owner=owner, minimum=0.0, strict=True)
    d = as_int(decisions, "decisions", owner=owner, minimum=1)
    if eps >= 1.0 or level >= 1.0:
        raise InvalidParameterError(f"risk and confidence of {owner} must lie in (0, 1); got {eps:g}, {level:g}.")
    beta = 1.0 - level
    lo, hi = d - 1, max(d, math.ceil(2.0 / eps * (math.log(1.0 / beta) + d)))
    while binom.cdf(d - 1, hi, eps) > beta:  # pragma: no cover - the bound above suffices
        hi *= 2
    while hi - lo > 1:  # the tail decreases in S: bisect for the first S where it is <= beta
        mid = (lo + hi) // 2
        if binom.cdf(d - 1, mid, eps) <= beta:
            hi = mid
        else:
            lo = mid
    return hi


class ScenarioMPC(Controller):
    """Scenario MPC: the plan must hold under S sampled disturbance sequences, S from the Campi-Garatti bound.

    At each solve, S sequences ``w^s_0..w^s_{N-1}`` are drawn from the law; with the input
    ``u^s_k = v_k + K (x^s_k - z_k)`` (``feedback="state"``, a fixed affine feedback on the scenario's own state)
    or ``u^s_k = v_k`` (``feedback="none"``, one input shared by every scenario), the scenario program over
    ``v_0..v_{N-1}`` is::

        min  sum_{k<N} z_k' Qt z_k + v_k' R v_k + z_N' (Qt + P) z_N      (nominal cost, w = 0)
        s.t. z_{k+1} = A z_k + B v_k,  z_0 = x,   x^s_k = z_k + e^s_k,   e^s_{k+1} = A_F e^s_k + w^s_k
             H x^s_k <= g (k = 1..N),  F u^s_k <= c (k < N),  x^s_N in T (if a terminal_set is given),  every s

    with ``A_F = A + B K`` (or A). Every scenario row of one constraint shares its left-hand side (``H z_k``), so
    the QP keeps one row per constraint and stage with the largest ``h' e^s_k`` over the scenarios: the same
    feasible set and optimum as the S-fold program, one QP on DAQP or OSQP. With d = ``N nu`` decision variables
    and ``S = scenario_count(risk, confidence, d)`` (smallest S with ``sum_{i<d} C(S,i) eps^i (1-eps)^(S-i) <= 1 -
    confidence``), the plan violates some constraint of the horizon with probability at most ``risk``, with
    confidence ``confidence`` over the draw (a joint chance constraint, Campi and Garatti 2008). The move is
    ``u = v_0``. Scenario MPC has no recursive feasibility guarantee (fresh scenarios each step); use
    ``on_failure="fallback"`` to replay the last plan with its feedback.

    Scenario draws: the rows of ``law.sample(rng, S * N)`` reshaped to (S, N, nx), one call per solve, with
    ``rng = numpy.random.default_rng(seed)`` made at construction (it is not reset between Monte Carlo runs).

    Parameters
    ----------
    model : LinearSystem
        Nominal model (``D = 0``, no measured disturbance); ``C`` maps output constraints into X.
    disturbance : Gaussian or Empirical
        The law of w (dimension nx).
    horizon : int
        N >= 1.
    risk : float, default 0.1
        The violation level eps of the scenario program, in (0, 1).
    confidence : float, default 0.99
        ``1 - beta`` of the Campi-Garatti bound, in (0, 1).
    scenarios : int, optional
        S; default ``scenario_count(risk, confidence, N nu)``. ``achieved_confidence`` reports what a given S gives.
    feedback : {"state", "none"}
        The scenario inputs: ``v_k + K (x^s_k - z_k)`` or the shared ``v_k``.
    weights : Weights, optional
        ``x``, ``u`` (positive definite), ``y`` (as ``C' Qy C``) and ``terminal``; default
        ``Weights(x=1, u=1, terminal="lqr")``.
    constraints : Constraints, optional
        ``x``, ``y``, ``u`` bounds or polytopes (no ``du``, no ``soft``) and ``terminal_set`` (for every scenario).
    K : array_like, shape (nu, nx), optional
        The feedback gain (``u = K x``); default the LQR gain of ``(A, B, Qt, R)``.
    seed : int, default 0
        Seed of the scenario draws.
    on_failure : {"raise", "fallback"}
        With "fallback", a failed solve applies the last optimal plan's policy.
    solver : {"daqp", "osqp"}
        QP backend.
    solver_options : mapping, optional
        Backend settings.
    """

    __slots__ = ("_core", "risk", "confidence", "scenarios", "feedback", "achieved_confidence", "terminal_set",
                 "_law", "_rng", "_H", "_rows", "_A_F")
    _core: RobustCore
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _step, _fallback, cost_terms, feasible_set = core_step, core_fallback, core_cost_terms, core_feasible_set
    risk: float
    confidence: float
    scenarios: int
    feedback: str
    achieved_confidence: float
    terminal_set: Polytope | None
    _law: Any
    _rng: np.random.Generator
    _H: FloatArray
    _rows: tuple[int, int, int]
    _A_F: FloatArray

    def __init__(self, model: LinearSystem, disturbance: Gaussian | Empirical, horizon: int, *, risk: float = 0.1,
                 confidence: float = 0.99, scenarios: int | None = None, feedback: str = "state",
                 weights: Weights | None = None, constraints: Constraints | None = None, K: Any = None,
                 seed: int = 0, on_failure: str = "raise", solver: str = "daqp",
                 solver_options: Mapping[str, Any] | None = None) -> None:
        owner = "ScenarioMPC"
        setup = resolve_stochastic(owner, model, disturbance, horizon, weights, constraints, K)
        if isinstance(risk, Mapping):
            raise InvalidParameterError(f"The 'risk' parameter of {owner} must be one number (the scenario program "
                                        f"bounds one joint chance constraint); got {risk!r}.")
        eps = risk_levels(risk, owner)[0]
        level = as_float(confidence, "confidence", owner=owner, minimum=0.0, strict=True)
        if level >= 1.0:
            raise InvalidParameterError(f"The 'confidence' parameter of {owner} must be in (0, 1); got {level:g}.")
        mode = as_choice(feedback, "feedback", owner=owner, choices=("state", "none"))
        N, nx, nu = setup.horizon, setup.model.nx, setup.model.nu
        d = N * nu
        S = scenario_count(eps, level, d) if scenarios is None else as_int(scenarios, "scenarios", owner=owner,
                                                                           minimum=1)
        A_F = setup.A_K if mode == "state" else setup.A
        T = setup.terminal_set
        X, U = setup.X, setup.U
        FK = U.A @ setup.K if mode == "state" else np.zeros((U.n_constraints, nx))
        TA = T.A if T is not None else np.zeros((0, nx))
        # one matrix for every tightening: e^s_k mapped by the rows of X, of F K, of T (columns of theta's tau)
        rows = (X.n_constraints, U.n_constraints, TA.shape[0])
        H = _scenario_map(A_F, np.vstack([X.A, FK, TA]), rows, N)
        qp = _scenario_qp(setup, rows, T)
        # theta = (x, tau): the core solves at x through a backend that draws the scenarios and appends tau; the
        # cost involves x only (its block gives the cost of a plan); the plan's feedback is K with "state" only
        core = RobustCore(setup, qp, owner, keep_inaccurate=self.on_failure == "raise", solver=solver,
                          solver_options=solver_options, feedback=mode == "state",
                          layout=ParameterLayout(slice(0, nx), None, None, None, qp.n_parameters), cost_block=nx)
        self._set(_core=core, risk=eps, confidence=level, scenarios=S, feedback=mode,
                  achieved_confidence=scenario_confidence(S, eps, d), terminal_set=T, _law=setup.W,
                  _rng=np.random.default_rng(as_int(seed, "seed", owner=owner, minimum=0)), _H=H, _rows=rows,
                  _A_F=A_F)
        core.backend = _ScenarioBackend(core.backend, self._draw)

    @property
    def decisions(self) -> int:
        """The number d = N nu of decision variables the scenario count is based on."""
        return int(self.horizon * self.nu)

    def tightening(self, W: Any) -> FloatArray:
        """The theta tail for scenario draws ``W`` (S, N, nx): the largest ``h' e^s_k`` of each constraint row and
        stage over the scenarios (X rows at k = 1..N, input rows at k < N, terminal rows at N)."""
        Wa = np.asarray(W, dtype=np.float64)
        return np.asarray((Wa.reshape(Wa.shape[0], -1) @ self._H).max(axis=0))

    def _draw(self, x: FloatArray) -> FloatArray:
        S, N = self.scenarios, self.horizon
        W = self._law.sample(self._rng, S * N).reshape(S, N, self.nx)
        return np.concatenate([x, self.tightening(W)])

    # -- the per-step path: draw, solve, move v_0 (a fallback plays the plan's policy) -------------------------
    def _summary(self) -> str:
        qp = self.qp
        return (f"nx={self.nx}, nu={self.nu}, horizon={self.horizon}, risk={self.risk:g}, "
                f"confidence={self.confidence:g}, scenarios={self.scenarios}, feedback={self.feedback!r}; QP: "
                f"{qp.n_variables} variables, {qp.n_constraints} rows")

    # -- the protocol ------------------------------------------------------------------------------
    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """X and U as given: one joint "chance" constraint over the horizon (each spec carries its ``risk``),
        imposed on every drawn scenario; the terminal set (if any) on x_N, for every scenario."""
        specs = self._core.nominal_specs("chance", {"x": self.risk, "y": self.risk, "u": self.risk})
        if self.terminal_set is not None:
            specs += (ConstraintSpec("x_N", "chance", set=self.terminal_set, risk=self.risk),)
        return specs

    def export(self) -> Export:
        """The reduced scenario QP over ``v_0..v_{N-1}`` in ``theta = (x, tau)``: ``extra["move"]`` maps its
        solution to ``u = v_0``; tau is drawn at each step as the column maxima of ``W @ extra["scenario_map"]``
        (W the (S, N nx) draws, ``extra["scenarios"]`` = S)."""
        return self._core.exported({"controller": self, "scenario_map": self._H, "scenarios": self.scenarios})

    def certificate(self) -> RobustCertificate:
        """No invariance certificate exists for scenario MPC; this checks that the terminal set (if any) is in X."""
        checks = () if self.terminal_set is None else (
            inclusion_check("terminal set inside X", [self.terminal_set], self._core.setup.X),)
        return RobustCertificate("ScenarioMPC", checks)


def _scenario_map(A_F: FloatArray, H: FloatArray, rows: tuple[int, int, int], N: int) -> FloatArray:
    """The matrix G with ``w^s (flattened w_0..w_{N-1}) @ G`` = every tightened row's ``h' e^s_k``, in theta's order.

    ``e_k = sum_{j<k} A_F^(k-1-j) w_j``; columns: X rows at k = 1..N, F K rows at k = 0..N-1, T rows at N."""
    nx = A_F.shape[0]
    rx, ru, rt = rows
    powers = [np.eye(nx)]
    for _ in range(N):
        powers.append(A_F @ powers[-1])

    def block(Hr: FloatArray, k: int) -> FloatArray:  # (N nx, rows): h' e_k as a map of w
        G = np.zeros((N * nx, Hr.shape[0]))
        for j in range(k):
            G[j * nx:(j + 1) * nx] = (Hr @ powers[k - 1 - j]).T
        return G

    HX, HU, HT = H[:rx], H[rx:rx + ru], H[rx + ru:]
    cols = [block(HX, k) for k in range(1, N + 1)] + [block(HU, k) for k in range(N)] + [block(HT, N)]
    return np.hstack(cols)


class _ScenarioBackend:
    """Draws the scenarios and completes theta = (x, tightening) before each solve of the inner backend."""

    __slots__ = ("inner", "draw", "name")

    def __init__(self, inner: Any, draw: Any) -> None:
        self.inner, self.draw, self.name = inner, draw, getattr(inner, "name", "")

    def solve(self, theta: FloatArray, active: bool = True) -> Any:
        return self.inner.solve(self.draw(theta), active)


def _scenario_qp(setup: RobustSetup, rows: tuple[int, int, int], T: Polytope | None) -> Any:
    """The reduced scenario QP over ``v_0..v_{N-1}``, ``theta = (x, tau_x (k = 1..N), tau_u (k < N), tau_T)``."""
    nx, nu = setup.B.shape
    N = setup.horizon
    X, U = setup.X, setup.U
    rx, ru, rt = rows
    nz, nth = N * nu, nx + N * (rx + ru) + rt
    T0 = np.zeros((nx, nth))
    T0[:, :nx] = np.eye(nx)
    Z = nominal_expressions(setup.A, setup.B, N, nz, 0, (np.zeros((nx, nz)), T0))
    b = QPBuilder(nz, nth, False)

    def tau(start: int, count: int) -> FloatArray:
        M = np.zeros((count, nth))
        M[:, start:start + count] = np.eye(count)
        return M

    for k in range(N):
        b.cost(Z[k], setup.Qt)
        Sv = np.zeros((nu, nz))
        Sv[:, k * nu:(k + 1) * nu] = np.eye(nu)
        b.cost(Expression(Sv, np.zeros((nu, nth)), np.zeros(nu)), setup.R)
        if rx:
            b.bound(Expression(X.A @ Z[k + 1].S, X.A @ Z[k + 1].T + tau(nx + k * rx, rx), np.zeros(rx)),
                    np.full(rx, -np.inf), np.asarray(X.b, dtype=np.float64))
        if ru:
            b.bound(Expression(U.A @ Sv, tau(nx + N * rx + k * ru, ru), np.zeros(ru)), np.full(ru, -np.inf),
                    np.asarray(U.b, dtype=np.float64))
    b.cost(Z[N], setup.P_total)
    if T is not None and rt:
        b.bound(Expression(T.A @ Z[N].S, T.A @ Z[N].T + tau(nx + N * (rx + ru), rt), np.zeros(rt)),
                np.full(rt, -np.inf), np.asarray(T.b, dtype=np.float64))
    return b.finish(np.full(nz, -np.inf), np.full(nz, np.inf))
