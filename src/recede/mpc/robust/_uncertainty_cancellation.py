"""AdaptiveRobustMPC: adaptive robust MPC by uncertainty cancellation (Sinha, Harrison, Richards, Pavone 2022/2023,
as the notes' section 5 presents it), on the constraint-tightening QP of ``_adaptive.py``."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._controller import Controller, Step
from ..._validate import as_choice, as_int, as_matrix, describe
from ...errors import InvalidParameterError
from ...sets import Box, Polytope, Zonotope
from ...systems import LinearSystem, as_linear_system
from ._adaptive_tightening import (Hooks, Learner, LearningMemory, adaptive_qp, adaptive_views, check_estimator,
                                   check_features, learner_certificate, learner_constraint_specs, learner_feasible_set)
from .._constraints import Constraints
from .._robust_core import Plan, RobustCore, core_cost_terms, core_summary, robust_views
from .._robust_design import admissible, invariant_set, nonempty, resolve_robust, tighten
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["AdaptiveRobustMPC"]

_OWNER = "AdaptiveRobustMPC"


class AdaptiveRobustMPC(Controller):
    """Adaptive robust MPC with matched-uncertainty cancellation (Sinha et al. 2022, 2023).

    The plant is ``x+ = A x + B u + g(x) + v`` with ``B`` of full column rank, ``g(x) = Phi(x) a`` for unknown
    ``a`` in the estimator's initial set ``Theta_0`` and ``v`` in its (Box) noise set V. With the left inverse
    ``B+ = (B'B)^-1 B'``, the move is::

        u = ubar_0 - B+ g_hat(x),       g_hat(x) = Phi(x) a_hat,

    which cancels the matched part ``B B+ g`` up to the estimation error. The planned policy
    ``u_k = ubar_k + K e_k - B+ g_hat`` gives the error dynamics ``e+ = (A + B K) e + d`` with the compound
    disturbance ``d = (I - B B+) g + B B+ (g - g_hat) + v`` in

    .. math::

        D(t) = (I - B B^+) G \\oplus B B^+ \\tilde G(t) \\oplus V,

    ``G = {Phi(x) a : x in X, a in Theta_0}`` (bounded with ``|Phi_ij(x)| <= M_ij``: the Box of half-widths
    ``M |a|_max``) and ``G~(t)`` the estimation-error set. The set-membership estimator gives the interval hull
    ``[lo_j, hi_j]`` of its parameter set; ``a_hat`` is its midpoint, so ``|a_j - a_hat_j| <= rho_j`` (the
    half-width) and ``B B+ G~(t)`` lies in ``sum_j sigma_j D_j`` with ``D_j = rho_j(0) B B+ Box(+-M_j)`` and
    ``sigma_j = rho_j(t) / rho_j(0)``. The parameter set never grows, so ``sigma`` never grows and ``D(t)``
    shrinks monotonically.

    The QP is the constraint-tightening QP (``xbar_0 = x``) over ``ubar_0..ubar_{N-1}`` with
    ``E_k(sigma) = sum_{i<k} (A + B K)^i D(sigma)``::

        min  sum_{k<N} xhat_k' Qt xhat_k + ubar_k' R ubar_k + xhat_N' (Qt + P) xhat_N
        s.t. xbar_k in X - E_k(sigma),  ubar_k in U - B+ G - K E_k(sigma) (k < N),  xbar_N in Xf - E_N(sigma)

    Xf is the maximal RPI set of ``(A + B K)`` under ``D(1)`` (the largest D) inside ``{x in X : K x in U - B+ G}``;
    it is RPI for every smaller D. The tightening is affine in ``sigma``, which is a parameter of the QP, so the
    constraints are re-tightened at every step as D shrinks, with fixed QP matrices.

    Recursive feasibility holds because ``sigma`` never grows: the plan of time t shifted with the disturbance
    feedback (``ubar_{k+1|t} + K (A+BK)^k d(t)``, ``K xbar`` at the end) satisfies the constraints tightened by
    ``E_k(sigma_t)`` (as in Chisci et al. 2001, since ``d(t) in D(sigma_t)``), and tightening by
    ``E_k(sigma_{t+1}) <= E_k(sigma_t)`` is weaker. So the problem stays feasible and X, U hold for every
    disturbance sequence allowed by the model.

    With ``cost_model="learned"`` (default) the cost follows ``xhat_{k+1} = A xhat_k + B ubar_k +
    (I - B B+) g_hat(xhat_k)`` (the loop with the matched part cancelled; offsets as in ``AdaptiveTighteningMPC``);
    with ``"nominal"`` it follows the nominal model.

    Parameters
    ----------
    model : LinearSystem
        Nominal model ``(A, B)``, ``B`` of full column rank, ``D = 0``; ``C`` maps output constraints into X.
    horizon : int
        N >= 1.
    features : callable
        ``Phi(x)`` returning the ``(nx, n_params)`` regressor (picklable for process-based Monte Carlo).
    estimator : SetMembershipEstimator
        Its ``initial_set`` is ``Theta_0`` and its ``noise_set`` is V (a Box of dimension nx).
    feature_bound : float or array_like, shape (nx, n_params)
        ``M`` with ``|Phi_ij(x)| <= M_ij`` for every x in X (a scalar applies to every entry).
    weights : Weights, optional
        ``x``, ``u`` (positive definite), ``y`` and ``terminal``; default ``Weights(x=1, u=1, terminal="lqr")``.
    constraints : Constraints, optional
        ``x``, ``y`` and ``u`` bounds or polytopes (hard), ``terminal_set`` (must then be RPI under D(1)).
    K : array_like, shape (nu, nx), optional
        Stabilising gain (``u = K x``); default the LQR gain of ``(A, B, Qt, R)``.
    cost_model : {"learned", "nominal"}, default "learned"
        The model the cost is evaluated on.
    refinements : int, default 1
        Re-evaluations of the learned offsets along the new prediction (one QP solve each).
    on_failure : {"raise", "fallback"}
        With "fallback", a failed solve applies the last plan's policy ``ubar_k + K (x - xbar_k) - B+ g_hat(x)``.
    solver_options : mapping, optional
        DAQP settings.

    Notes
    -----
    Successive calls are successive samples of one closed loop (see ``AdaptiveTighteningMPC``).
    ``compound_disturbance()`` is D(t) as a Zonotope; ``scales`` is ``sigma``.
    """

    __slots__ = ("_core", "_learner", "terminal_set", "planned_input_set", "B_pinv", "matched", "uncertainty",
                 "cost_model", "_scaled_parts", "_fixed_parts", "_rho0")
    _core: RobustCore
    _learner: Learner
    _memory: LearningMemory
    terminal_set: Polytope          # Xf (untightened)
    planned_input_set: Polytope     # U - B+ G, that ubar_k + K e_k must meet
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _summary, cost_terms = core_summary, core_cost_terms
    features, estimator, refinements, adaptive, estimator_state, estimate, samples, learned_prediction, tightened = (
        adaptive_views())
    B_pinv: FloatArray
    matched: FloatArray
    uncertainty: Box
    cost_model: str
    _scaled_parts: tuple[Zonotope, ...]
    _fixed_parts: tuple[Zonotope, ...]
    _rho0: FloatArray

    def __init__(self, model: LinearSystem, horizon: int, *, features: Any, estimator: Any, feature_bound: Any,
                 weights: Weights | None = None, constraints: Constraints | None = None, K: Any = None,
                 cost_model: str = "learned", refinements: int = 1, on_failure: str = "raise",
                 solver_options: Mapping[str, Any] | None = None) -> None:
        model = as_linear_system(model, "model", _OWNER)
        nx, nu = model.nx, model.nu
        B = np.asarray(model.B, dtype=np.float64)
        rank = int(np.linalg.matrix_rank(B))
        if rank < nu:
            raise InvalidParameterError(
                f"The model B of {_OWNER} must have full column rank (nu={nu}) for the left inverse "
                f"B+ = (B'B)^-1 B'; its rank is {rank} (remove redundant actuators).")
        n_params = check_features(features, nx, nu, _OWNER, with_input=False)
        check_estimator(estimator, n_params, nx, _OWNER, set_only=True)
        V = estimator.noise_set
        if not isinstance(V, Box):
            raise InvalidParameterError(
                f"The noise set of the estimator of {_OWNER} must be a Box (V enters the compound disturbance "
                f"set as a zonotope); got {describe(V)}.")
        M = np.full((nx, n_params), float(feature_bound)) if np.ndim(feature_bound) == 0 else as_matrix(
            feature_bound, "feature_bound", owner=_OWNER, shape=(nx, n_params), labels=("nx", "n_params"))
        if not np.isfinite(M).all() or np.any(M < 0):
            raise InvalidParameterError(
                f"The 'feature_bound' parameter of {_OWNER} must be finite and >= 0 (|Phi_ij(x)| <= M_ij); "
                f"got {describe(M)}.")
        hull = estimator.initial_set
        lo = -np.asarray(hull.support(-np.eye(n_params)), dtype=np.float64)
        hi = np.asarray(hull.support(np.eye(n_params)), dtype=np.float64)
        a_max = np.maximum(np.abs(lo), np.abs(hi))
        rho0 = 0.5 * (hi - lo)
        B_pinv = np.linalg.solve(B.T @ B, B.T)
        matched = B @ B_pinv
        G = Box(-M @ a_max, M @ a_max)
        fixed = ((np.eye(nx) - matched) @ Zonotope.from_box(G), Zonotope.from_box(V))
        scaled = tuple(matched @ Zonotope.from_box(Box(-rho0[j] * M[:, j], rho0[j] * M[:, j]))
                       for j in range(n_params))
        D_max = fixed[0] + fixed[1]
        for Z in scaled:
            D_max = D_max + Z
        setup = resolve_robust(_OWNER, model, D_max, horizon, weights, constraints, K, interior=False)
        mode = as_choice(cost_model, "cost_model", owner=_OWNER, choices=("learned", "nominal"))
        n_ref = as_int(refinements, "refinements", owner=_OWNER, minimum=0)
        U_plan = nonempty(tighten(setup.U, B_pinv @ Zonotope.from_box(G)),
                          "input set left after the cancellation term, U - B+ G", _OWNER)
        if setup.terminal_set is None:
            Xf = invariant_set(setup.A_K, admissible(setup.X, U_plan, setup.K), D_max,
                               "terminal set (MRPI under the largest D)", _OWNER)
        else:
            Xf = setup.terminal_set
        aqp = adaptive_qp(setup, fixed, scaled, U_plan, Xf, _OWNER)
        # theta = (x, sigma, c); its layout names x only (what feasible_set projects onto)
        core = RobustCore(setup, aqp.qp, _OWNER, keep_inaccurate=self.on_failure == "raise",
                          solver_options=solver_options)
        learner = Learner(core, features, estimator, n_ref if mode == "learned" else 0, aqp, False,
                          Hooks(self._estimate, self._sigma, self._learned))
        self._set(_core=core, _learner=learner, terminal_set=Xf, planned_input_set=U_plan, B_pinv=B_pinv,
                  matched=matched, uncertainty=G, cost_model=mode, _scaled_parts=scaled, _fixed_parts=fixed,
                  _rho0=rho0)

    def _new_memory(self) -> LearningMemory:
        return self._learner.memory()

    # -- the estimate, its error bound and the cancellation ----------------------------------------
    def _hull(self, state: Any) -> tuple[FloatArray, FloatArray]:
        n = self.estimator.n_params
        H = self.estimator.directions
        if H.shape == (2 * n, n) and np.array_equal(H, np.vstack([np.eye(n), -np.eye(n)])):
            # default directions: the support values are the interval hull (with Theta_0's own bounds)
            P0 = self.estimator.initial_set
            hi0 = np.asarray(P0.support(np.eye(n)), dtype=np.float64)
            lo0 = -np.asarray(P0.support(-np.eye(n)), dtype=np.float64)
            hi, lo = np.minimum(state.h[:n], hi0), np.maximum(-state.h[n:], lo0)
            return lo, np.maximum(hi, lo)
        box = state.interval_hull()
        return np.asarray(box.lo, dtype=np.float64), np.asarray(box.hi, dtype=np.float64)

    def _estimate(self, state: Any) -> FloatArray:
        lo, hi = self._hull(state)
        return 0.5 * (lo + hi)

    def _sigma(self, state: Any, previous: FloatArray) -> FloatArray:
        lo, hi = self._hull(state)
        rho = 0.5 * (hi - lo)
        ratio = np.divide(rho, self._rho0, out=np.zeros_like(rho), where=self._rho0 > 0)
        return np.clip(ratio, 0.0, 1.0)

    def _learned(self, x: FloatArray, u: FloatArray, a: FloatArray) -> FloatArray:
        if self.cost_model == "nominal":
            return np.zeros(self.nx)
        g = self._learner.phi(x, u) @ a
        return np.asarray(g - self.matched @ g)

    def _cancel(self, x: FloatArray) -> FloatArray:
        return np.asarray(self.B_pinv @ (self._learner.phi(x, np.zeros(self.nu)) @ self._memory.estimate))

    # -- the per-step path: learn, solve, move ubar_0 - B+ g_hat(x) --------------------------------------------
    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        return self._learner.step(self._memory, x, r, u_prev, v, detail, self._move)

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        return self._learner.fallback(failed, self._memory, self._planned_move)

    def _move(self, z: FloatArray, x: FloatArray) -> FloatArray:
        return np.asarray(z[:self.nu] - self._cancel(x))

    def _planned_move(self, plan: Plan, age: int, x: FloatArray) -> FloatArray:
        return np.asarray(self._core.planned_move(plan, age, x) - self._cancel(x))

    # -- the protocol ------------------------------------------------------------------------------
    constraint_specs, feasible_set = learner_constraint_specs, learner_feasible_set
    certificate = learner_certificate

    # -- views ------------------------------------------------------------------------------------
    @property
    def scales(self) -> FloatArray:
        """``sigma``: the current size of each parameter's estimation-error part of D (1 at the start)."""
        return self._memory.sigma.copy()

    @property
    def error_bound(self) -> FloatArray:
        """``rho``: the half-widths bounding ``|a_j - a_hat_j|`` at the last solve."""
        return np.asarray(self._memory.sigma * self._rho0)

    def compound_disturbance(self, scales: Any = None) -> Zonotope:
        """``D = (I - B B+) G + sum_j sigma_j D_j + V`` at the current (or the given) scales."""
        sigma = self._memory.sigma if scales is None else np.clip(
            as_matrix(np.reshape(scales, (1, -1)), "scales", owner=f"{_OWNER}.compound_disturbance",
                      shape=(1, self._rho0.size), labels=("1", "n_params"))[0], 0.0, 1.0)
        D = self._fixed_parts[0] + self._fixed_parts[1]
        for s, Z in zip(sigma, self._scaled_parts):
            D = D + Z * float(s)
        return D
