"""Adaptive constraint-tightening MPC (the notes' section 5) and what it shares with adaptive robust MPC.

Both controllers are for ``x+ = A x + B u + g(x, u) + v`` with ``(A, B)`` known and ``g`` unknown, learned as
``g_hat(x, u) = Phi(x, u) a_hat`` (features ``Phi`` given by the user, shape ``(nx, n_params)``) from the
measurements ``y(t) = x(t) - A x(t-1) - B u(t-1) = g + v``. Safety comes from a constraint-tightening QP on the
nominal model ``xbar+ = A xbar + B ubar`` (``xbar_0 = x``, Chisci, Rossiter and Zappa 2001) whose tightening sets
are ``E_k = D + (A+BK) D + ... + (A+BK)^{k-1} D``; the learned model only shapes the cost. The QP's parameter is
``theta = (x, sigma, c_0..c_{N-1})``:

* ``sigma`` scales parts of ``D = D_fixed + sum_j sigma_j D_j`` (``0 <= sigma_j <= 1``; empty for
  :class:`AdaptiveTighteningMPC`), so the tightening ``h_{E_k}(a) = sum_{i<k} h_D((A+BK)^i' a)`` is affine in
  ``sigma`` and the QP's matrices never change;
* ``c_k`` are the learned model's offsets: the cost is evaluated on ``xhat_{k+1} = A xhat_k + B ubar_k + c_k``,
  ``xhat_0 = x``, with ``c_k`` the learned term evaluated along a reference trajectory (the previous step's
  learned prediction, shifted), then re-evaluated along the new prediction ``refinements`` times (each one
  QP solve). For features that do not depend on the state and input this is exact.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, Memory, Step
from ..._validate import as_int, describe
from ...errors import DimensionError, InfeasibleError, InvalidParameterError
from ...estimation import RLS, BayesianRLS, SetMembershipEstimator
from ...qp import ParametricQP, Status
from ...sets import Polytope, feasible_set
from ...systems import LinearSystem
from .._constraints import Constraints
from .._formulation import Expression, QPBuilder
from .._robust_core import Call, Plan, RobustCore, core_cost_terms, core_summary, robust_views, tightened_spec
from .._robust_design import (Check, RobustCertificate, RobustSetup, admissible, inclusion_check, invariance_check,
                      invariant_set, nominal_expressions, nonempty, resolve_robust)
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["AdaptiveTighteningMPC", "LearningMemory", "Learner", "Hooks", "point_estimate", "adaptive_views",
           "learner_constraint_specs", "learner_feasible_set", "learner_certificate",
           "AdaptiveQP", "adaptive_qp", "check_features", "check_estimator"]

_OWNER = "AdaptiveTighteningMPC"


class LearningMemory(Memory):
    """Per-loop memory of an adaptive controller: the last optimal plan (``plan``, ``age``) and the learning
    (the estimator's state, the sample the next call takes in, the last learned prediction, the estimate and
    the tightening scales); ``reset()`` restores the estimator's initial state."""

    __slots__ = ("initial", "n_params", "n_sigma", "state", "x_prev", "u_prev", "Xhat", "Uhat", "estimate", "sigma",
                 "samples")

    def __init__(self, initial: Any, n_params: int, n_sigma: int) -> None:
        self.initial, self.n_params, self.n_sigma = initial, n_params, n_sigma
        super().__init__()

    def reset(self) -> None:
        """Forget the plan and what was learned (the estimator's initial state again)."""
        super().reset()
        self.state = self.initial                     # the estimator's state (estimators return new ones)
        self.x_prev: FloatArray | None = None         # the last state a move was applied at
        self.u_prev: FloatArray | None = None         # that move
        self.Xhat: FloatArray | None = None           # the last learned prediction xhat_0..xhat_N
        self.Uhat: FloatArray | None = None           # its inputs ubar_0..ubar_{N-1}
        self.estimate = np.zeros(self.n_params)       # a_hat used at the last solve
        self.sigma = np.ones(self.n_sigma)            # the tightening scales (never grow)
        self.samples = 0                              # measurements taken in


def check_features(features: Any, nx: int, nu: int, owner: str, *, with_input: bool) -> int:
    """Check a feature map (callable ``Phi(x, u)`` or ``Phi(x)``) at the origin; return n_params."""
    if not callable(features):
        raise InvalidParameterError(
            f"The 'features' parameter of {owner} must be a callable returning the regressor matrix Phi "
            f"(shape (nx, n_params)); got {describe(features)}.")
    try:
        value = features(np.zeros(nx), np.zeros(nu)) if with_input else features(np.zeros(nx))
    except Exception as exc:  # the user's function: report what failed, whatever it was
        call = "features(x, u)" if with_input else "features(x)"
        raise InvalidParameterError(f"The 'features' of {owner} failed when called as {call} at the origin: "
                                    f"{type(exc).__name__}: {exc}") from exc
    Phi = np.asarray(value, dtype=np.float64)
    if Phi.ndim != 2 or Phi.shape[0] != nx or Phi.shape[1] < 1:
        raise DimensionError(
            f"The 'features' of {owner} must return a matrix of shape (nx={nx}, n_params); got shape "
            f"{np.shape(value)}.")
    if not np.isfinite(Phi).all():
        raise InvalidParameterError(f"The 'features' of {owner} returned non-finite values at the origin.")
    return int(Phi.shape[1])


def check_estimator(estimator: Any, n_params: int, nx: int, owner: str, *, set_only: bool) -> None:
    """Check the estimator type and its sizes against the features."""
    kinds: tuple[type, ...] = (SetMembershipEstimator,) if set_only else (RLS, BayesianRLS, SetMembershipEstimator)
    if not isinstance(estimator, kinds):
        names = " or ".join(k.__name__ for k in kinds)
        why = " (the error bound must be hard and never grow)" if set_only else ""
        raise InvalidParameterError(
            f"The 'estimator' parameter of {owner} must be a recede.estimation {names}{why}; got "
            f"{describe(estimator)}.")
    size = int(getattr(estimator, "n_params"))
    if size != n_params:
        raise DimensionError(
            f"The estimator of {owner} has n_params={size} but the features have {n_params} columns.")
    if isinstance(estimator, SetMembershipEstimator) and estimator.ny != nx:
        raise DimensionError(
            f"The noise set of the estimator of {owner} has dimension {estimator.ny}; it must be nx={nx} (the "
            "measurement is y = x+ - A x - B u).")


class AdaptiveQP:
    """The adaptive QP and its tightening tables (``sets(sigma)`` gives the tightened sets at ``sigma``)."""

    __slots__ = ("qp", "n_sigma", "rows")

    def __init__(self, qp: ParametricQP, n_sigma: int,
                 rows: dict[str, list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]]]) -> None:
        self.qp, self.n_sigma, self.rows = qp, n_sigma, rows

    def sets(self, sigma: FloatArray) -> dict[str, list[Polytope]]:
        """The tightened sets at ``sigma``: ``{"x": [X - E_k], "u": [U' - K E_k], "terminal": [Xf - E_N]}``."""
        return {name: [Polytope(M, b - h0 - Hs @ sigma) for (M, b, h0, Hs) in table]
                for name, table in self.rows.items()}


def _supports(M: FloatArray, A_K: FloatArray, sets: Sequence[Any], N: int) -> FloatArray:
    """``out[k, j, :] = sum_{i<k} h_{sets[j]}(M A_K^i)`` for k = 0..N (rows of M as directions)."""
    out = np.zeros((N + 1, len(sets), M.shape[0]))
    if M.shape[0] == 0:
        return out
    D = M.copy()
    for i in range(N):
        for j, S in enumerate(sets):
            out[i + 1, j] = out[i, j] + np.atleast_1d(np.asarray(S.support(D), dtype=np.float64))
        D = D @ A_K
    return out


def adaptive_qp(setup: RobustSetup, fixed: Sequence[Any], scaled: Sequence[Any], U_plan: Any, Xf: Any,
                owner: str) -> AdaptiveQP:
    """The QP of the module docstring over ``z = (ubar_0..ubar_{N-1})``, ``theta = (x, sigma, c)``.

    ``D = sum(fixed) + sum_j sigma_j scaled[j]``; the rows are ``xbar_k in X - E_k`` (k < N),
    ``ubar_k in U_plan - K E_k`` (k < N) and ``xbar_N in Xf - E_N``, each checked non-empty at ``sigma = 1``.
    """
    A, B, K, A_K = setup.A, setup.B, setup.K, setup.A_K
    nx, nu = B.shape
    N, ns = setup.horizon, len(scaled)
    nz, nth = N * nu, nx + ns + N * nx
    T0 = np.zeros((nx, nth))
    T0[:, :nx] = np.eye(nx)
    Xbar = nominal_expressions(A, B, N, nz, 0, (np.zeros((nx, nz)), T0))
    That = [T0]
    for k in range(N):
        Tk = A @ That[-1]
        Tk[:, nx + ns + k * nx: nx + ns + (k + 1) * nx] += np.eye(nx)
        That.append(Tk)
    b = QPBuilder(nz, nth, False)
    rows: dict[str, list[tuple[FloatArray, FloatArray, FloatArray, FloatArray]]] = {"x": [], "u": [], "terminal": []}

    def add(name: str, M: FloatArray, rhs: FloatArray, e: Expression, tables: FloatArray, k: int) -> None:
        h0 = tables[k, :len(fixed)].sum(axis=0) if len(fixed) else np.zeros(M.shape[0])
        Hs = tables[k, len(fixed):].T if ns else np.zeros((M.shape[0], 0))
        worst = rhs - h0 - Hs.sum(axis=1)
        nonempty(Polytope(M, worst), f"tightened set ({name}, stage {k}) at the largest disturbance set", owner)
        rows[name].append((M, rhs, h0, Hs))
        if M.shape[0] == 0:
            return
        T = M @ e.T
        T[:, nx:nx + ns] += Hs
        b.bound(Expression(M @ e.S, T, np.zeros(M.shape[0])), np.full(M.shape[0], -np.inf), rhs - h0)

    allsets = list(fixed) + list(scaled)
    tx = _supports(setup.X.A, A_K, allsets, N)
    tu = _supports(U_plan.A @ K, A_K, allsets, N)
    tf = _supports(Xf.A, A_K, allsets, N)
    for k in range(N):
        Su = np.zeros((nu, nz))
        Su[:, k * nu:(k + 1) * nu] = np.eye(nu)
        u_k = Expression(Su, np.zeros((nu, nth)), np.zeros(nu))
        b.cost(Expression(Xbar[k].S, That[k], np.zeros(nx)), setup.Qt)
        b.cost(u_k, setup.R)
        add("x", setup.X.A, setup.X.b, Xbar[k], tx, k)
        add("u", U_plan.A, U_plan.b, u_k, tu, k)
    b.cost(Expression(Xbar[N].S, That[N], np.zeros(nx)), setup.P_total)
    add("terminal", Xf.A, Xf.b, Xbar[N], tf, N)
    ub = np.full(nz, np.inf)
    return AdaptiveQP(b.finish(-ub, ub), ns, rows)


class Hooks(NamedTuple):
    """What differs between the adaptive controllers: the estimate ``a_hat`` of an estimator state, the
    tightening scales ``sigma`` (given the previous ones), the learned term ``c(x, u, a_hat)`` of the cost model."""

    estimate: Callable[[Any], FloatArray]
    sigma: Callable[[Any, FloatArray], FloatArray]
    learned: Callable[[FloatArray, FloatArray, FloatArray], FloatArray]


def point_estimate(state: Any) -> FloatArray:
    """The parameter estimate of an estimator state: its ``x`` (RLS, BayesianRLS) or its ``estimate``."""
    return np.asarray(state.x if hasattr(state, "P") else state.estimate, dtype=np.float64)


class Learner:
    """The learning part of an adaptive controller (held as ``_learner`` beside its ``RobustCore``): the
    features and estimator, the adaptive QP with its tightening tables, and the per-step pieces (taking in the
    last measurement, the offsets of the learned cost model, the QP solves with their refinements)."""

    __slots__ = ("core", "features", "estimator", "refinements", "adaptive", "with_input", "hooks")

    def __init__(self, core: RobustCore, features: Callable[..., Any], estimator: Any, refinements: int,
                 adaptive: AdaptiveQP, with_input: bool, hooks: Hooks) -> None:
        self.core, self.features, self.estimator, self.refinements = core, features, estimator, refinements
        self.adaptive, self.with_input, self.hooks = adaptive, with_input, hooks

    def memory(self) -> LearningMemory:
        """A fresh per-loop memory (the estimator's initial state)."""
        return LearningMemory(self.estimator.initial_state(), int(self.estimator.n_params), self.adaptive.n_sigma)

    def phi(self, x: FloatArray, u: FloatArray) -> FloatArray:
        """The regressor ``Phi(x, u)`` (or ``Phi(x)``), checked finite and of shape (nx, n_params)."""
        value = self.features(x, u) if self.with_input else self.features(x)
        Phi = np.asarray(value, dtype=np.float64)
        nx = self.core.setup.A.shape[0]
        if Phi.shape != (nx, self.estimator.n_params) or not np.isfinite(Phi).all():
            raise InvalidParameterError(
                f"The 'features' of {self.core.owner} must return a finite ({nx}, "
                f"{self.estimator.n_params}) matrix; got {describe(Phi)} at x={np.array2string(x, precision=4)}.")
        return Phi

    def take_in(self, L: LearningMemory, x: FloatArray) -> None:
        """Update the estimator with the measurement the last move made: ``y = x - A x_prev - B u_prev``."""
        if L.x_prev is None or L.u_prev is None:
            return
        x0, u0 = L.x_prev, L.u_prev
        L.x_prev = L.u_prev = None  # each sample is taken in once
        s = self.core.setup
        y = x - s.A @ x0 - s.B @ u0
        try:
            L.state = self.estimator.update(L.state, self.phi(x0, u0), y)
        except InfeasibleError as exc:
            raise InfeasibleError(
                f"{self.core.owner}: the measurement x - A x_prev - B u_prev is explained by no parameter in "
                f"the estimator's set ({exc}). Successive calls must be successive samples of one closed loop "
                "(start a new loop with ctrl.replace()), and g must be Phi a + v with a in the initial set and "
                "v in the noise set.") from exc
        L.samples += 1

    def rollout(self, x: FloatArray, Ubar: FloatArray, a: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The learned prediction from x under Ubar and its offsets c_k, shapes (N+1, nx) and (N, nx)."""
        s, learned = self.core.setup, self.hooks.learned
        A, B = s.A, s.B
        N = Ubar.shape[0]
        X = np.empty((N + 1, x.size))
        c = np.empty((N, x.size))
        X[0] = x
        for k in range(N):
            c[k] = learned(X[k], Ubar[k], a)
            X[k + 1] = A @ X[k] + B @ Ubar[k] + c[k]
        return X, c

    def solve(self, L: LearningMemory, x: FloatArray, full: bool) -> tuple[Any, FloatArray]:
        """Take in the last measurement, then solve the QP at ``theta = (x, sigma, c)`` (and refine c):
        the result and the theta it was solved at."""
        self.take_in(L, x)
        hooks, backend = self.hooks, self.core.backend
        a = hooks.estimate(L.state)
        sigma = np.minimum(hooks.sigma(L.state, L.sigma), L.sigma)
        N, nu = self.core.setup.horizon, self.core.setup.B.shape[1]
        if L.Xhat is None or L.Uhat is None:
            Xr, Ur = np.tile(x, (N, 1)), np.zeros((N, nu))
        else:
            Xr = np.vstack([x, L.Xhat[2:], L.Xhat[-1:]])
            Ur = np.vstack([L.Uhat[1:], L.Uhat[-1:]])
        c = np.array([hooks.learned(Xr[k], Ur[k], a) for k in range(N)])
        p = np.concatenate([x, sigma, c.ravel()])
        res = backend.solve(p, full)
        for _ in range(self.refinements):
            if res.status is not Status.OPTIMAL:
                break
            _, c = self.rollout(x, res.z.reshape(N, nu), a)
            p = np.concatenate([x, sigma, c.ravel()])
            res = backend.solve(p, full)
        L.estimate, L.sigma = a, sigma
        if res.status is Status.OPTIMAL:
            Ubar = res.z.reshape(N, nu).copy()
            L.Xhat, _ = self.rollout(x, Ubar, a)
            L.Uhat = Ubar
        return res, p

    def step(self, L: LearningMemory, x: Any, r: Any, u_prev: Any, v: Any, detail: bool,
             move: Callable[[FloatArray, FloatArray], FloatArray] | None = None) -> Step:
        """One step of an adaptive controller: check, learn, solve, report (an optimal move is remembered as
        the sample the next call takes in)."""
        core = self.core
        owner = core.call_owner(detail)
        core.check_call(owner, r, v, u_prev)
        xa = core.state(x, owner)
        res, p = self.solve(L, xa, detail)
        step = core.report(res, Call(xa, p, detail), move)
        if step.status is Status.OPTIMAL and step.u is not None:
            L.x_prev, L.u_prev = xa.copy(), step.u.copy()
        return step

    def fallback(self, failed: Step, L: LearningMemory,
                 planned: Callable[[Plan, int, FloatArray], FloatArray] | None = None) -> Step:
        """The core's fallback; its move is remembered as the sample the next call takes in."""
        step = self.core.fallback(failed, L, planned)
        if step.status is Status.FALLBACK and step.u is not None:
            L.x_prev, L.u_prev = failed.context.x.copy(), step.u.copy()
        return step

    def feasible_set(self, sigma: FloatArray, region: Any = None) -> Polytope:
        """The states where the QP is feasible at the tightening ``sigma`` (exact projection; the learned
        offsets enter the cost only)."""
        core = self.core
        G, Wv, S = core.qp.one_sided()
        nx, ns = core.setup.A.shape[0], self.adaptive.n_sigma
        W_now = np.asarray(Wv) + np.asarray(S)[:, nx:nx + ns] @ sigma
        view = SimpleNamespace(qp=SimpleNamespace(one_sided=lambda: (G, W_now, np.asarray(S)[:, :nx])),
                               layout=core.layout)
        return feasible_set(view, region)

    def constraint_specs(self, sigma: FloatArray, terminal_set: Polytope) -> tuple[ConstraintSpec, ...]:
        """X and U as given ("hard"), and at the tightening ``sigma`` the last stage's ``X - E_{N-1}``,
        ``U' - K E_{N-1}`` and ``Xf - E_N`` on xbar_N ("tightened")."""
        core, sets = self.core, self.adaptive.sets(sigma)
        s = core.setup
        return core.nominal_specs() + (tightened_spec("x", sets["x"][-1], s.X),
                                       tightened_spec("u", sets["u"][-1], s.U),
                                       tightened_spec("x_N", sets["terminal"][-1], terminal_set))

    def certificate(self, terminal_set: Polytope, planned_input_set: Polytope) -> RobustCertificate:
        """LP checks at the largest disturbance set: Xf robustly invariant with K Xf in U' and Xf in X."""
        s, Xf = self.core.setup, terminal_set
        checks: tuple[Check, ...] = (
            invariance_check("Xf robustly invariant for A + B K under the largest D, with K Xf inside U'", Xf,
                             s.A_K, s.W, planned_input_set, s.K),
            inclusion_check("Xf inside X", [Xf], s.X),
        )
        return RobustCertificate(self.core.owner, checks)


#: The names ``adaptive_views()`` returns properties for, in order.
ADAPTIVE_VIEW_NAMES = ("features", "estimator", "refinements", "adaptive", "estimator_state", "estimate", "samples",
                       "learned_prediction", "tightened")

_ADAPTIVE_VIEWS: dict[str, property] = {
    "features": property(lambda self: self._learner.features, doc="The feature map Phi."),
    "estimator": property(lambda self: self._learner.estimator, doc="The parameter estimator."),
    "refinements": property(lambda self: self._learner.refinements,
                            doc="Re-evaluations of the learned offsets per step (one QP solve each)."),
    "adaptive": property(lambda self: self._learner.adaptive, doc="The adaptive QP and its tightening tables."),
    "estimator_state": property(lambda self: self._memory.state,
                                doc="The estimator's current state (an EstimatorState or a SetMembershipState)."),
    "estimate": property(lambda self: self._memory.estimate.copy(),
                         doc="The parameter estimate ``a_hat`` used at the last solve."),
    "samples": property(lambda self: self._memory.samples, doc="Measurements taken in so far in this loop."),
    "learned_prediction": property(
        lambda self: None if self._memory.Xhat is None else self._memory.Xhat.copy(),
        doc="The last solve's learned-model prediction ``xhat_0..xhat_N`` (None before the first one)."),
    "tightened": property(lambda self: self._learner.adaptive.sets(self._memory.sigma),
                          doc="The current tightened sets ``{\"x\": [X - E_k], \"u\": [U' - K E_k], "
                              "\"terminal\": [Xf - E_N]}``."),
}


def learner_constraint_specs(self: Any) -> tuple[ConstraintSpec, ...]:
    """X and U as given ("hard"); the current last-stage tightened sets and ``Xf - E_N`` ("tightened")."""
    return self._learner.constraint_specs(self._memory.sigma, self.terminal_set)


def learner_feasible_set(self: Any, region: Any = None) -> Polytope:
    """The states where the QP is feasible at the current tightening (exact projection; the learned offsets
    enter the cost only)."""
    return self._learner.feasible_set(self._memory.sigma, region)


def learner_certificate(self: Any) -> RobustCertificate:
    """LP checks at the largest disturbance set: Xf robustly invariant with K Xf in U' and Xf in X."""
    return self._learner.certificate(self.terminal_set, self.planned_input_set)


def adaptive_views() -> tuple[property, ...]:
    """The shared read-only views of an adaptive controller holding ``_learner``, in ``ADAPTIVE_VIEW_NAMES``' order."""
    return tuple(_ADAPTIVE_VIEWS[name] for name in ADAPTIVE_VIEW_NAMES)


class AdaptiveTighteningMPC(Controller):
    """Adaptive constraint-tightening MPC (the notes' section 5): safe by tightening, learned cost.

    For ``x+ = A x + B u + g(x, u) + v`` with ``w = g + v`` in the set W for all ``x in X``, ``u in U``, the QP
    over ``ubar_0..ubar_{N-1}`` is::

        min  sum_{k<N} xhat_k' Qt xhat_k + ubar_k' R ubar_k + xhat_N' (Qt + P) xhat_N
        s.t. xbar_0 = xhat_0 = x,  xbar_{k+1} = A xbar_k + B ubar_k,
             xhat_{k+1} = A xhat_k + B ubar_k + g_hat(xhat_k, ubar_k),
             xbar_k in X - E_k,  ubar_k in U - K E_k (k < N),  xbar_N in Xf - E_N

    with ``E_k = sum_{i<k} (A + B K)^i W`` and Xf the maximal RPI set of ``x+ = (A + B K) x + w`` inside
    ``{x in X : K x in U}`` (or the given terminal set). The move is ``u = ubar_0``. Recursive feasibility and
    robust constraint satisfaction do not depend on ``g_hat`` (only the cost does), so any estimator works;
    ``g_hat = Phi(x, u) a_hat`` is updated at every call from ``y = x - A x_prev - B u_prev``. The learned
    model enters the QP as offsets ``c_k = g_hat`` evaluated along a reference trajectory (see the module
    docstring), so the QP stays the same and convex.

    Parameters
    ----------
    model : LinearSystem
        Nominal model ``(A, B)`` (``D = 0``, no measured disturbance); ``C`` maps output constraints into X.
    disturbance : Polytope, Box or Zonotope
        W, bounding ``g(x, u) + v`` over X and U; contains the origin.
    horizon : int
        N >= 1.
    features : callable
        ``Phi(x, u)`` returning the ``(nx, n_params)`` regressor (picklable, e.g. a module-level function,
        for process-based Monte Carlo).
    estimator : RLS, BayesianRLS or SetMembershipEstimator
        The parameter estimator (its ``n_params`` matches the features); updated once per call.
    weights : Weights, optional
        ``x``, ``u`` (positive definite), ``y`` and ``terminal``; default ``Weights(x=1, u=1, terminal="lqr")``.
    constraints : Constraints, optional
        ``x``, ``y`` and ``u`` bounds or polytopes (hard) and ``terminal_set``.
    K : array_like, shape (nu, nx), optional
        Stabilising gain (``u = K x``); default the LQR gain of ``(A, B, Qt, R)``.
    refinements : int, default 1
        Re-evaluations of the offsets along the new learned prediction (one more QP solve each).
    on_failure : {"raise", "fallback"}
        With "fallback", a failed solve applies the last plan's policy ``ubar_k + K (x - xbar_k)``.
    solver_options : mapping, optional
        DAQP settings.

    Notes
    -----
    Successive calls are successive samples of one closed loop: each call first takes in the measurement
    made by the previous call's move. Use ``ctrl.replace()`` for a new loop (``rc.monte_carlo`` resets the
    estimator between runs with ``reset()``).
    """

    __slots__ = ("_core", "_learner", "terminal_set", "planned_input_set")
    _core: RobustCore
    _learner: Learner
    _memory: LearningMemory
    terminal_set: Polytope          # Xf (untightened)
    planned_input_set: Polytope     # U, that ubar_k + K e_k must meet
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _summary, cost_terms = core_summary, core_cost_terms
    features, estimator, refinements, adaptive, estimator_state, estimate, samples, learned_prediction, tightened = (
        adaptive_views())

    def __init__(self, model: LinearSystem, disturbance: Any, horizon: int, *, features: Any, estimator: Any,
                 weights: Weights | None = None, constraints: Constraints | None = None, K: Any = None,
                 refinements: int = 1, on_failure: str = "raise",
                 solver_options: Mapping[str, Any] | None = None) -> None:
        setup = resolve_robust(_OWNER, model, disturbance, horizon, weights, constraints, K, interior=False)
        nx, nu = setup.B.shape
        n_params = check_features(features, nx, nu, _OWNER, with_input=True)
        check_estimator(estimator, n_params, nx, _OWNER, set_only=False)
        n_ref = as_int(refinements, "refinements", owner=_OWNER, minimum=0)
        if setup.terminal_set is None:
            Xf = invariant_set(setup.A_K, admissible(setup.X, setup.U, setup.K), setup.W, "terminal set (MRPI)",
                               _OWNER)
        else:
            Xf = setup.terminal_set
        aqp = adaptive_qp(setup, [setup.W], [], setup.U, Xf, _OWNER)
        # theta = (x, sigma, c); its layout names x only (what feasible_set projects onto)
        core = RobustCore(setup, aqp.qp, _OWNER, keep_inaccurate=self.on_failure == "raise",
                          solver_options=solver_options)
        hooks = Hooks(point_estimate, lambda state, previous: previous, self._learned)
        self._set(_core=core, _learner=Learner(core, features, estimator, n_ref, aqp, True, hooks), terminal_set=Xf,
                  planned_input_set=setup.U)

    def _new_memory(self) -> LearningMemory:
        return self._learner.memory()

    def _learned(self, x: FloatArray, u: FloatArray, a: FloatArray) -> FloatArray:
        """The learned term of the cost model at ``(x, u)``: ``Phi(x, u) a_hat``."""
        return self._learner.phi(x, u) @ a

    # -- the per-step path: learn, solve, move ubar_0 (a fallback plays ubar_k + K (x - xbar_k)) ----------------
    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        return self._learner.step(self._memory, x, r, u_prev, v, detail)

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        return self._learner.fallback(failed, self._memory)

    # -- the protocol ------------------------------------------------------------------------------------------
    constraint_specs, feasible_set = learner_constraint_specs, learner_feasible_set
    certificate = learner_certificate
