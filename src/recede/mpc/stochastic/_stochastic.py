"""StochasticMPC: individual chance constraints by tightening with the error law of the prestabilised loop.

For ``x+ = A x + B u + w``, ``w`` i.i.d. with a known law (``Gaussian`` or ``Empirical``), the input is split
as ``u = v + K (x - z)`` with a nominal state ``z+ = A z + B v``. The error ``e = x - z`` then evolves as
``e+ = (A + B K) e + w`` whatever v is, so its law at every age is known offline. A chance constraint
``P[h' x <= g] >= 1 - eps`` holds whenever ``h' z <= g - q`` with q the (1 - eps)-quantile of ``h' e``:
the tightening functions below compute q at every age of the error (a probabilistic reachable set per
constraint row).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.stats import binom, norm

from ..._frozen import view
from ..._controller import ConstraintSpec, Controller, Export, Memory, Step
from ..._docstrings import shared_doc
from ..._validate import as_choice, as_float, as_int
from ...errors import InvalidParameterError
from ...qp import QPBackend, Status
from ...sets import Polytope
from ...systems import LinearSystem
from .._constraints import Constraints
from ._distributions import Empirical, Gaussian, check_distribution
from .._formulation import Expression, ParameterLayout, QPBuilder
from .._robust_core import (Call, RobustCore, core_cost_terms,
                           core_feasible_set, lazy_prediction, robust_views, tightened_spec)
from .._robust_design import (RobustCertificate, RobustSetup, add_polytope, admissible, inclusion_check,
                              invariance_check, invariant_set, nominal_expressions, nonempty, resolve_robust)
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["StochasticMPC", "gaussian_tightening", "sampled_tightening", "order_statistic", "error_horizon",
           "resolve_stochastic", "risk_levels"]

#: The error law is tabulated up to the age where ||(A + B K)^t||_2 falls below this (then held).
_DECAY = 1e-9
_MAX_AGE = 300


def error_horizon(A_K: FloatArray, tol: float = _DECAY, cap: int = _MAX_AGE) -> int:
    """The smallest age T with ``||(A + B K)^T||_2 <= tol`` (at most ``cap``)."""
    M = np.eye(A_K.shape[0])
    for t in range(1, cap + 1):
        M = A_K @ M
        if np.linalg.norm(M, 2) <= tol:
            return t
    return cap


def gaussian_tightening(A_K: FloatArray, mean: FloatArray, covariance: FloatArray, H: FloatArray, risk: FloatArray,
                        ages: int) -> FloatArray:
    """Exact quantiles of ``h' e_t`` for Gaussian w: rows ``t = 0..ages`` of ``H m_t + z sqrt(diag(H S_t H'))``.

    ``e_0 = 0``, ``e_{t+1} = A_K e_t + w_t``: ``m_{t+1} = A_K m_t + mean``, ``S_{t+1} = A_K S_t A_K' + covariance``,
    ``z = Phi^-1(1 - risk)`` per row. Row ``ages`` is the supremum over every age ``t >= ages`` (the ages
    are followed until ``||A_K^t|| <= 1e-9`` and the limit comes from the discrete Lyapunov equation), so the
    table covers all times when the last row is held. Shape (ages + 1, rows).
    """
    n = A_K.shape[0]
    z = norm.ppf(1.0 - np.asarray(risk, dtype=np.float64))
    far = max(ages, error_horizon(A_K, 1e-12, 5000))
    m, S = np.zeros(n), np.zeros((n, n))
    rows = []
    for _ in range(far + 1):
        rows.append(H @ m + z * np.sqrt(np.clip(np.einsum("ij,jk,ik->i", H, S, H), 0.0, None)))
        m, S = A_K @ m + mean, A_K @ S @ A_K.T + covariance
    S_inf = scipy.linalg.solve_discrete_lyapunov(A_K, covariance)
    m_inf = np.linalg.solve(np.eye(n) - A_K, mean)
    limit = H @ m_inf + z * np.sqrt(np.clip(np.einsum("ij,jk,ik->i", H, S_inf, H), 0.0, None))
    table = np.array(rows[:ages + 1]).reshape(ages + 1, H.shape[0])
    table[ages] = np.max(np.vstack([table[ages:], np.array(rows[ages:]).reshape(-1, H.shape[0]), limit[None]]),
                         axis=0)
    return table


def order_statistic(samples: int, risk: float, confidence: float) -> int:
    """The smallest k with ``P[Binomial(samples, 1 - risk) <= k - 1] >= confidence``, or 0 if none.

    The k-th smallest of ``samples`` i.i.d. draws of a scalar X is then at least X's (1 - risk)-quantile
    with probability ``>= confidence`` (any law: the number of draws below the quantile is at most
    Binomial(samples, 1 - risk)). It exists iff ``1 - (1 - risk)^samples >= confidence``.
    """
    if 1.0 - (1.0 - risk) ** samples < confidence:
        return 0
    j = int(binom.ppf(confidence, samples, 1.0 - risk))
    while binom.cdf(j, samples, 1.0 - risk) < confidence:  # guard ppf's floating point
        j += 1
    while j > 0 and binom.cdf(j - 1, samples, 1.0 - risk) >= confidence:
        j -= 1
    return min(j + 1, samples)


def sampled_tightening(A_K: FloatArray, law: Any, H: FloatArray, risk: FloatArray, ages: int, samples: int,
                       confidence: float, rng: np.random.Generator) -> FloatArray:
    """Empirical quantiles of ``h' e_t``, ``t = 0..ages``, from ``samples`` i.i.d. error trajectories.

    Each trajectory draws its own ``w_0, w_1, ...`` from ``law.sample``. Row t, column i is the
    ``order_statistic(samples, risk_i, confidence)``-th smallest of the ``h_i' e_t``: with probability at
    least ``confidence`` (over the sampling) it is at least the (1 - risk_i)-quantile of ``h_i' e_t``, for
    each row and age separately. Row ``ages`` is the maximum over all rows (held for every later age;
    choose ``ages`` where ``A_K^ages`` has decayed). Shape (ages + 1, rows).
    """
    n, r = A_K.shape[0], H.shape[0]
    ks = np.array([order_statistic(samples, float(p), confidence) for p in np.atleast_1d(risk)], dtype=int)
    if np.any(ks == 0):
        raise InvalidParameterError(
            f"{samples} samples cannot give a quantile at risk {float(np.min(risk)):g} with confidence "
            f"{confidence:g}: it needs 1 - (1 - risk)^samples >= confidence.")
    table = np.zeros((ages + 1, r))
    e = np.zeros((samples, n))
    cols = np.arange(r)
    for t in range(ages + 1):
        if r:
            values = np.sort(e @ H.T, axis=0)
            table[t] = values[ks - 1, cols]
        e = e @ A_K.T + law.sample(rng, samples)
    if r:
        table[ages] = table.max(axis=0)
    return table


def risk_levels(risk: Any, owner: str) -> tuple[float, float]:
    """``(risk_x, risk_u)`` from a number in (0, 1) or a mapping ``{"x": .., "u": ..}``."""
    if isinstance(risk, Mapping):
        unknown = set(risk) - {"x", "u"}
        if unknown:
            raise InvalidParameterError(f"The 'risk' mapping of {owner} takes keys 'x' and 'u'; got {sorted(unknown)}.")
        pair = (risk.get("x", 0.1), risk.get("u", 0.1))
    else:
        pair = (risk, risk)
    out = []
    for label, p in zip(("x", "u"), pair):
        value = as_float(p, f"risk ({label})", owner=owner, minimum=0.0, strict=True)
        if value >= 1.0:
            raise InvalidParameterError(
                f"The 'risk' parameter of {owner} must be a probability in (0, 1) (the allowed violation "
                f"probability per constraint row and step); got {value:g} for {label}.")
        out.append(value)
    return out[0], out[1]


def resolve_stochastic(owner: str, model: Any, disturbance: Any, horizon: Any, weights: Any, constraints: Any,
                       K: Any) -> RobustSetup:
    """The robust designs' checks and resolution, with a distribution in place of the set W."""
    if isinstance(constraints, Constraints):
        if constraints.soft:
            raise InvalidParameterError(
                f"{owner} enforces chance constraints by tightening; Constraints.soft is not supported.")
        if constraints.du is not None:
            raise InvalidParameterError(f"Constraints.du is not supported by {owner} (its tightening covers x and u).")

    def check(w: Any, n: int, who: str) -> Any:
        return check_distribution(w, n, who)

    return resolve_robust(owner, model, disturbance, horizon, weights, constraints, K, interior=False, check=check)


class _Track:
    """The nominal state z and age of the error for the next step, the last optimal plan."""

    __slots__ = ("nominal", "age", "Z", "V", "index")

    def __init__(self) -> None:
        self.nominal: FloatArray | None = None   # z for the next step (None before the first)
        self.age = 0                             # age of the error process at the next step
        self.Z: FloatArray | None = None         # last optimal nominal plan z_0..z_N (or z_0 alone, rolled out lazily)
        self.V: FloatArray | None = None         # and its v_0..v_{N-1}
        self.index = 0                           # the step of that plan applied last


class TrackMemory(Memory):
    """Per-loop memory of StochasticMPC: the base's (unused plan, failures since the last optimal solve) and
    ``track``, the nominal state, error age and last optimal plan (its own ``age`` is the error's)."""

    __slots__ = ("track",)

    def reset(self) -> None:
        """Forget the nominal state and the plan (the next call starts at z_0 = x, error age 0)."""
        super().reset()
        self.track = _Track()


@shared_doc
class StochasticMPC(Controller):
    """Stochastic MPC with individual chance constraints, by tightening with the error law of ``A + B K``.

    The plant is ``x+ = A x + B u + w`` with w i.i.d. (``Gaussian`` or ``Empirical``). The controller applies
    ``u = v_0 + K (x - z_0)`` and keeps the nominal state ``z+ = A z + B v``; the error ``e = x - z`` follows
    ``e+ = (A + B K) e + w`` from ``e = 0`` whatever the QP decides, so the chance constraints

        P[h_i' x_t <= g_i] >= 1 - risk   (rows of X),      P[f_j' u_t <= c_j] >= 1 - risk_u   (rows of U)

    hold when ``h_i' z_t <= g_i - q_i(a)`` and ``f_j' v_t <= c_j - p_j(a)``, with ``q_i(a)`` the (1 - risk)-quantile
    of ``h_i' e`` at error age a and ``p_j(a)`` that of ``f_j' K e``. For a Gaussian these are exact
    (``H m_a + Phi^-1(1 - risk) sqrt(diag(H S_a H'))``, mean and covariance of ``e_a`` propagated);
    for an Empirical law (or ``method="sampling"``) they are order statistics of ``samples`` simulated
    error trajectories, each at least the true quantile with probability ``confidence`` (the k-th smallest
    of M draws, k the least with ``P[Bin(M, 1 - risk) < k] >= confidence``). The QP over ``v_0..v_{N-1}``::

        min  sum_{k<N} xh_k' Qt xh_k + uh_k' R uh_k + xh_N' (Qt + P) xh_N
        s.t. z_{k+1} = A z_k + B v_k,   H z_k <= g - q(a + k),  F v_k <= c - p(a + k)   (k < N),   z_N in Z_f

    where ``xh_k = z_k + (A + B K)^k (x - z_0) + m_k`` and ``uh_k = v_k + K ((A + B K)^k (x - z_0) + m_k)`` are the
    predicted means of x and u (``m_k`` the mean of the error the disturbance mean adds), and Z_f is the
    maximal positively invariant set of ``z+ = (A + B K) z`` inside ``{H z <= g - q_sup, F K z <= c - p_sup}``
    (the suprema over all ages). Recursive feasibility follows by shifting the plan (``v_N = K z_N``).

    How z_0 is chosen (``initialization``):

    - ``"indirect"`` (default; Hewing, Wabersich and Zeilinger, Automatica 2020, "indirect feedback"): z_0 is
      the measured state at the first call and ``z_{1|t-1}`` afterwards; the measurement enters through
      the cost only. The error age is the time since the first call, so the constraints hold in closed
      loop exactly as stated, at every time: ``P[h_i' x_t <= g_i] >= 1 - risk`` unconditionally.
    - ``"reset"`` (Farina, Giulioni, Magni and Scattolini 2015): z_0 = x (error age 0) when that QP is
      feasible, else ``z_{1|t-1}`` (age + 1), which is always feasible. The chance constraints then hold
      for the predictions made at each reset (conditionally on x there); the closed-loop, unconditional
      statement of "indirect" is not guaranteed, though it usually holds with room to spare.

    Parameters
    ----------
    .. shared:: robust_model
    disturbance : Gaussian or Empirical
        The law of w (dimension nx).
    horizon : int
        N >= 1.
    risk : float or mapping, default 0.1
        Allowed violation probability per constraint row and time step, in (0, 1); ``{"x": .., "u": ..}``
        sets state (and output) rows and input rows apart.
    weights : Weights, optional
        ``x``, ``u`` (positive definite), ``y`` (as ``C' Qy C``) and ``terminal``; default
        ``Weights(x=1, u=1, terminal="lqr")`` (identity matrices).
    constraints : Constraints, optional
        ``x``, ``y`` and ``u`` bounds or polytopes, each row a chance constraint (no ``du``, no ``soft``),
        and ``terminal_set`` (a Polytope for z_N, replacing Z_f).
    K : array_like, shape (nu, nx), optional
        Stabilising gain (``u = K x``); default the LQR gain of ``(A, B, Qt, R)``.
    initialization : {"indirect", "reset"}
        The scheme for z_0 (see above).
    method : {"auto", "gaussian", "sampling"}
        Quantiles in closed form (Gaussian only) or from simulated error trajectories; "auto" takes the
        closed form for a Gaussian.
    samples : int, default 20000
        Error trajectories for ``method="sampling"``.
    confidence : float, default 0.99
        For ``method="sampling"``: the probability that each sampled quantile is at least the true one.
    seed : int, default 0
        Seed of the sampling (``numpy.random.default_rng``).
    on_failure : {"raise", "fallback"}
        With "fallback", a failed solve applies the last optimal plan's policy ``v_j + K (x - z_j)``.
    solver : {"daqp", "osqp"}
        QP backend.
    solver_options : mapping, optional
        Backend settings.
    """

    __slots__ = ("_core", "_backend", "risk", "initialization", "method", "tightening", "tightened_state_set",
                 "tightened_input_set", "terminal_set", "_tau", "_ages", "_mean_error", "_powers", "_means")
    _core: RobustCore
    _backend: QPBackend  # the core's backend, solved through this slot
    _memory: TrackMemory
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    cost_terms, feasible_set = core_cost_terms, core_feasible_set
    risk: tuple[float, float]
    initialization: str
    method: str
    tightening: dict[str, FloatArray]
    tightened_state_set: Polytope
    tightened_input_set: Polytope
    terminal_set: Polytope
    _tau: FloatArray
    _ages: int
    _mean_error: FloatArray
    _powers: FloatArray
    _means: dict[str, Expression]

    def __init__(self, model: LinearSystem, disturbance: Gaussian | Empirical, horizon: int, *, risk: Any = 0.1,
                 weights: Weights | None = None, constraints: Constraints | None = None, K: Any = None,
                 initialization: str = "indirect", method: str = "auto", samples: int = 20_000,
                 confidence: float = 0.99, seed: int = 0, on_failure: str = "raise", solver: str = "daqp",
                 solver_options: Mapping[str, Any] | None = None) -> None:
        owner = "StochasticMPC"
        setup = resolve_stochastic(owner, model, disturbance, horizon, weights, constraints, K)
        risk_x, risk_u = risk_levels(risk, owner)
        init = as_choice(initialization, "initialization", owner=owner, choices=("indirect", "reset"))
        how = as_choice(method, "method", owner=owner, choices=("auto", "gaussian", "sampling"))
        law = setup.W
        if how == "auto":
            how = "gaussian" if isinstance(law, Gaussian) else "sampling"
        if how == "gaussian" and not isinstance(law, Gaussian):
            raise InvalidParameterError(f"method='gaussian' of {owner} needs a Gaussian disturbance; got {law!r}.")
        A_K, K_ = setup.A_K, setup.K
        X, U = setup.X, setup.U
        H = np.vstack([X.A, U.A @ K_])
        levels = np.concatenate([np.full(X.n_constraints, risk_x), np.full(U.n_constraints, risk_u)])
        if how == "gaussian":
            ages = error_horizon(A_K)
            table = gaussian_tightening(A_K, law.mean, law.covariance, H, levels, ages)
        else:
            M = as_int(samples, "samples", owner=owner, minimum=1)
            level = as_float(confidence, "confidence", owner=owner, minimum=0.0, strict=True)
            if level >= 1.0:
                raise InvalidParameterError(f"The 'confidence' parameter of {owner} must be in (0, 1); got {level:g}.")
            need = int(np.ceil(np.log(1.0 - level) / np.log(1.0 - float(levels.min())))) if levels.size else 1
            if levels.size and M < need:
                raise InvalidParameterError(
                    f"The 'samples' parameter of {owner} must be at least {need} for a sampled quantile at risk "
                    f"{float(levels.min()):g} with confidence {level:g} (1 - (1 - risk)^M >= confidence); got {M}.")
            ages = error_horizon(A_K, 1e-6, _MAX_AGE)
            rng = np.random.default_rng(as_int(seed, "seed", owner=owner, minimum=0))
            table = sampled_tightening(A_K, law, H, levels, ages, M, level, rng)
        rx = X.n_constraints
        qx, qu = table[:, :rx].copy(), table[:, rx:].copy()
        qx.flags.writeable = qu.flags.writeable = False
        Xs = nonempty(Polytope(X.A, X.b - qx[-1]), "tightened state set (at the largest error quantile)", owner)
        Us = nonempty(Polytope(U.A, U.b - qu[-1]), "tightened input set (at the largest error quantile)", owner)
        if setup.terminal_set is None:
            Zf = invariant_set(A_K, admissible(Xs, Us, K_), None, "terminal set", owner)
        else:
            Zf = setup.terminal_set
        N, nx = setup.horizon, setup.model.nx
        # the tightening vector of theta at each error age a: q(min(a + k, ages)), k < N, for x rows then u rows
        idx = np.minimum(np.arange(ages + 1)[:, None] + np.arange(N)[None, :], ages)
        tau = np.hstack([qx[idx].reshape(ages + 1, -1), qu[idx].reshape(ages + 1, -1)])
        powers = np.empty((N + 1, nx, nx))
        powers[0] = np.eye(nx)
        mean_error = np.zeros((N + 1, nx))
        for k in range(N):
            powers[k + 1] = A_K @ powers[k]
            mean_error[k + 1] = A_K @ mean_error[k] + law.mean
        qp, means = _stochastic_qp(setup, powers, mean_error, Zf)
        core = RobustCore(setup, qp, owner, keep_inaccurate=False, solver=solver, solver_options=solver_options,
                          layout=ParameterLayout(slice(0, nx), None, None, None, qp.n_parameters))
        self._set(_core=core, _backend=core.backend, risk=(risk_x, risk_u), initialization=init, method=how,
                  tightening={"x": qx, "u": qu}, tightened_state_set=Xs, tightened_input_set=Us, terminal_set=Zf,
                  _tau=tau, _ages=ages, _mean_error=mean_error, _powers=powers, _means=means)

    def _new_memory(self) -> TrackMemory:
        return TrackMemory()

    _track: _Track = view(
        "_memory.track", "The nominal state, error age and last optimal plan of this loop (in the per-loop memory).")

    # -- views ------------------------------------------------------------------------------------------
    @property
    def tightened(self) -> dict[str, Any]:
        """``{"x": (ages+1, rows of X), "u": (ages+1, rows of U), "terminal": Z_f}``: row a holds the tightening
        at error age a, the last row every later age."""
        return {"x": self.tightening["x"], "u": self.tightening["u"], "terminal": self.terminal_set}

    def certificate(self) -> RobustCertificate:
        """LP checks: Z_f invariant for ``A + B K`` with ``K Z_f`` inside the tightened U, and inside the tightened X."""
        s = self._core.setup
        checks = (invariance_check("Z_f invariant for A + B K with K Z_f inside U - p_sup", self.terminal_set, s.A_K,
                                   None, self.tightened_input_set, s.K),
                  inclusion_check("Z_f inside X - q_sup", [self.terminal_set], self.tightened_state_set))
        return RobustCertificate("StochasticMPC", checks)

    # -- per-step path ----------------------------------------------------------------------------------
    def _theta(self, x: FloatArray, z0: FloatArray, age: int) -> FloatArray:
        return np.concatenate([x, z0, self._tau[min(age, self._ages)]])

    def _plan_of(self, V: FloatArray, z0: FloatArray) -> FloatArray:
        """The nominal states ``z_0..z_N`` of the inputs V from z0."""
        N, s = self.horizon, self._core.setup
        Z = np.empty((N + 1, self.nx))
        Z[0] = z0
        for k in range(N):
            Z[k + 1] = s.A @ Z[k] + s.B @ V[k]
        return Z

    def _planned(self, j: int) -> tuple[FloatArray, FloatArray]:
        """``(z_j, v_j)`` of the last optimal plan, continued by ``v = K z`` beyond N."""
        track, N, s = self._memory.track, self.horizon, self._core.setup
        assert track.Z is not None and track.V is not None
        if track.Z.ndim == 1:  # only z_0 kept so far: roll the plan out
            track.Z = self._plan_of(track.V, track.Z)
        if j < N:
            return track.Z[j], track.V[j]
        z = np.linalg.matrix_power(s.A_K, j - N) @ track.Z[N]
        return z, s.K @ z

    def _solve_at(self, x: FloatArray) -> tuple[Any, FloatArray, FloatArray, int]:
        """Solve at x: (result, theta, z0, age) of the accepted QP (the last one tried if none is optimal)."""
        track = self._memory.track
        candidates: list[tuple[FloatArray, int]] = []
        if track.nominal is None or self.initialization == "reset":
            candidates.append((x, 0))
        if track.nominal is not None:
            candidates.append((track.nominal, track.age))
        res = theta = None
        for z0, age in candidates:
            theta = self._theta(x, z0, age)
            res = self._backend.solve(theta)
            if res.status is Status.OPTIMAL:
                return res, theta, z0, age
        assert res is not None and theta is not None
        return res, theta, candidates[-1][0], candidates[-1][1]

    def _accept(self, res: Any, x: FloatArray, z0: FloatArray, age: int) -> FloatArray:
        track, s = self._memory.track, self._core.setup
        V = res.z.reshape(self.horizon, self.nu)
        track.Z, track.V, track.index = z0.copy(), V, 0  # Z: z_0 only until the full plan is needed
        track.nominal, track.age = s.A @ z0 + s.B @ V[0], age + 1
        return np.asarray(V[0] + s.K @ (x - z0))

    def _prediction(self, Z: FloatArray, V: FloatArray, x: FloatArray, z0: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predicted means ``xh_0..xh_N`` and ``uh_0..uh_{N-1}`` of a nominal plan from x."""
        err = self._powers @ (x - z0) + self._mean_error
        return Z + err, V + err[:-1] @ self._core.setup.K.T

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """Solve the chance-constrained problem at state ``x`` (``X``, ``U`` and ``Y = X C'`` of the Solution are
        the predicted means of x, u and y); r and v must be None, u_prev is accepted and ignored."""
        core = self._core
        owner = core.call_owner(detail)
        core.check_call(owner, r, v, u_prev)
        xa = core.state(x, owner)
        res, theta, z0, age = self._solve_at(xa)
        call = Call(xa, theta, detail)
        if res.status is not Status.OPTIMAL:
            return Step(res.status, None, None, None, call, res.message, res.iterations, res.solve_time)
        u = self._accept(res, xa, z0, age)
        if not detail:
            return Step.brief(Status.OPTIMAL, u, None, None, call, res.message)
        self._planned(0)  # rolls the plan out
        track = self._memory.track
        assert track.Z is not None and track.V is not None
        Xm, Um = self._prediction(track.Z, track.V, xa, z0)
        return Step(Status.OPTIMAL, u, Um, None, call, res.message, res.iterations, res.solve_time,
                    core.cost(res.objective, theta), res.active, 0.0, lazy_prediction(Xm, core.setup.C))

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        """Step j of the last optimal plan with its feedback, ``v_j + K (x - z_j)`` (``v = K z`` beyond N)."""
        track, call = self._memory.track, failed.context
        if track.Z is None:
            return failed._replace(message=f"{failed.message}; no earlier plan to fall back on") if call.detail \
                else failed
        s, xa = self._core.setup, call.x
        j = track.index + 1
        z, v = self._planned(j)
        track.index = j
        track.nominal, track.age = s.A @ z + s.B @ v, track.age + 1
        u = np.asarray(v + s.K @ (xa - z))
        note = f"{failed.message}; applied step {j} of the last optimal plan with its feedback"
        if not call.detail:
            return Step(Status.FALLBACK, u, None, None, call, note, cause=failed.status)
        N = self.horizon
        plan = [self._planned(j + k) for k in range(N + 1)]
        Zs, Vs = np.array([p[0] for p in plan]), np.array([p[1] for p in plan[:N]])
        Xm, Um = self._prediction(Zs, Vs, xa, Zs[0])
        return Step(Status.FALLBACK, u, Um, None, call, note, failed.iterations, failed.solve_time, float("nan"), (),
                    0.0, lazy_prediction(Xm, s.C), failed.status)

    def _summary(self) -> str:
        qp = self.qp
        return (f"nx={self.nx}, nu={self.nu}, horizon={self.horizon}, risk={self.risk}, "
                f"initialization={self.initialization!r}, method={self.method!r}; QP: {qp.n_variables} variables, "
                f"{qp.n_constraints} rows")

    # -- the protocol ------------------------------------------------------------------------------------
    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """X and U as given, each row a "chance" constraint (``risk`` of x and y rows, of u rows); the tightened
        sets at the largest quantile, ``X - q_sup`` and ``U - p_sup`` ("tightened"; at error age a the QP imposes
        ``q(a + k)``), and Z_f on z_N."""
        rx, ru = self.risk
        s = self._core.setup
        return self._core.nominal_specs("chance", {"x": rx, "y": rx, "u": ru}) + (
            tightened_spec("x", self.tightened_state_set, s.X), tightened_spec("u", self.tightened_input_set, s.U),
            ConstraintSpec("x_N", "hard", set=self.terminal_set))

    def export(self) -> Export:
        """The QP over ``v_0..v_{N-1}`` in ``theta = (x, z_0, tau)``: ``extra["move"]`` maps its solution to
        ``u = v_0 + K (x - z_0)``, ``extra["tightening"]`` is the table of tau by error age (row
        ``min(age, ages)``), ``extra["nominal"]`` says how z_0 and the age are chosen; ``"X"``, ``"Y"``, ``"U"``
        are the predicted means."""
        core = self._core
        s = core.setup
        nx, nu = s.B.shape
        nz, nth = self.qp.n_variables, self.qp.n_parameters
        S, T = np.zeros((nu, nz)), np.zeros((nu, nth))
        S[:, :nu] = np.eye(nu)
        T[:, :nx], T[:, nx:2 * nx] = s.K, -s.K
        extra = {"move": Expression(S, T, np.zeros(nu)), "K": s.K, "tightening": self._tau, "controller": self,
                 "nominal": self.initialization}
        return Export(self.qp, self.layout, core.u_index(), dict(self._means), s.model, s.horizon, 0, "condensed",
                      core.solver, extra)


def _stochastic_qp(setup: RobustSetup, powers: FloatArray, mean_error: FloatArray, Zf: Polytope
                   ) -> tuple[Any, dict[str, Expression]]:
    """The QP of :class:`StochasticMPC` over ``v_0..v_{N-1}``, ``theta = (x, z_0, tau)``, and the predicted
    means ``"X"`` (xh_0..xh_N), ``"Y"`` (``C xh_k``) and ``"U"`` (uh_0..uh_{N-1}) as stacked expressions."""
    nx, nu = setup.B.shape
    N = setup.horizon
    X, U = setup.X, setup.U
    rx, ru = X.n_constraints, U.n_constraints
    nz, nth = N * nu, 2 * nx + N * (rx + ru)
    T0 = np.zeros((nx, nth))
    T0[:, nx:2 * nx] = np.eye(nx)
    Z = nominal_expressions(setup.A, setup.B, N, nz, 0, (np.zeros((nx, nz)), T0))
    D = np.zeros((nx, nth))  # x - z_0
    D[:, :nx], D[:, nx:2 * nx] = np.eye(nx), -np.eye(nx)
    K = setup.K
    b = QPBuilder(nz, nth, False)
    means_x, means_u = [], []
    for k in range(N):
        means_x.append(Expression(Z[k].S, Z[k].T + powers[k] @ D, mean_error[k].copy()))
        b.cost(means_x[-1], setup.Qt)
        Sv = np.zeros((nu, nz))
        Sv[:, k * nu:(k + 1) * nu] = np.eye(nu)
        means_u.append(Expression(Sv, K @ powers[k] @ D, K @ mean_error[k]))
        b.cost(means_u[-1], setup.R)
        if rx and k:  # k = 0: z_0 is given (measured, or the shifted plan's z_1, which satisfies it)
            Tq = np.zeros((rx, nth))
            Tq[:, 2 * nx + k * rx: 2 * nx + (k + 1) * rx] = np.eye(rx)
            b.bound(Expression(X.A @ Z[k].S, X.A @ Z[k].T + Tq, np.zeros(rx)), np.full(rx, -np.inf),
                    np.asarray(X.b, dtype=np.float64))
        if ru:
            Tp = np.zeros((ru, nth))
            start = 2 * nx + N * rx + k * ru
            Tp[:, start:start + ru] = np.eye(ru)
            b.bound(Expression(U.A @ Sv, Tp, np.zeros(ru)), np.full(ru, -np.inf), np.asarray(U.b, dtype=np.float64))
    means_x.append(Expression(Z[N].S, Z[N].T + powers[N] @ D, mean_error[N].copy()))
    b.cost(means_x[-1], setup.P_total)
    add_polytope(b, Zf, Z[N])
    CN = np.kron(np.eye(N + 1), setup.C)
    SX, TX, cX = (np.vstack([e.S for e in means_x]), np.vstack([e.T for e in means_x]),
                  np.concatenate([e.c for e in means_x]))
    means = {"X": Expression(SX, TX, cX), "Y": Expression(CN @ SX, CN @ TX, CN @ cX),
             "U": Expression(np.vstack([e.S for e in means_u]), np.vstack([e.T for e in means_u]),
                             np.concatenate([e.c for e in means_u]))}
    return b.finish(np.full(nz, -np.inf), np.full(nz, np.inf)), means
