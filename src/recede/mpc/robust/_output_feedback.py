"""OutputFeedbackTubeMPC: robust output-feedback tube MPC (Mayne, Rakovic, Findeisen, Allgower 2006)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..._frozen import view
from ..._controller import Controller, Export, Memory, Solution, Step
from ..._validate import as_float, as_matrix, as_vector
from ...control import dlqr
from ...errors import InvalidParameterError
from ...qp import Status
from ...sets import Box, Polytope, Zonotope, minimal_invariant_set
from ...systems import LinearSystem
from .._constraints import Constraints
from .._robust_core import (Call, RobustCore, core_cost_terms,
                           core_feasible_set, core_summary, robust_views, tube_constraint_specs)
from .._robust_design import (Check, RobustCertificate, admissible, check_disturbance, inclusion_check, invariance_check,
                      invariant_set, nonempty, resolve_robust, tighten)
from ._tube import tube_qp
from .._weights import Weights

FloatArray = NDArray[np.float64]

__all__ = ["OutputFeedbackTubeMPC"]

_OWNER = "OutputFeedbackTubeMPC"
_INFLATE = 1e-3  # relative thickness added to a flat disturbance set so the mRPI method applies


def _zonotope(S: Any) -> Zonotope | None:
    if isinstance(S, Box):
        return Zonotope.from_box(S)
    return S if isinstance(S, Zonotope) else None


def _sum(P: Any, Q: Any) -> Any:
    """Minkowski sum, exact: a Zonotope when both are zonotopes, else from vertex sums."""
    zp, zq = _zonotope(P), _zonotope(Q)
    if zp is not None and zq is not None:
        return zp + zq
    VP, VQ = np.asarray(P.vertices()), np.asarray(Q.vertices())
    return Polytope.from_vertices((VP[:, None, :] + VQ[None, :, :]).reshape(-1, VP.shape[1]))


def _image(M: FloatArray, S: Any) -> Any:
    z = _zonotope(S)
    if z is not None:
        return M @ z
    return Polytope.from_vertices(np.asarray(S.vertices()) @ M.T)


def _full(S: Any, n: int) -> Any:
    """S itself when full-dimensional, else S plus a thin box (a conservative outer set)."""
    z = _zonotope(S)
    rank = np.linalg.matrix_rank(z.generators) if z is not None else np.linalg.matrix_rank(
        np.asarray(S.vertices()) - np.asarray(S.vertices()).mean(axis=0))
    if rank == n:
        return S
    probe = np.vstack([np.eye(n), -np.eye(n)])
    extent = float(np.max(np.atleast_1d(S.support(probe))))
    thin = Box(-_INFLATE * extent * np.ones(n), _INFLATE * extent * np.ones(n))
    return _sum(S, thin)


class ObserverMemory(Memory):
    """Per-loop memory: the last optimal plan (``plan``, ``age``) and the observer's estimate with what its next
    update needs (the last measurement and the last move)."""

    __slots__ = ("x_hat", "y_last", "u_last")

    def reset(self) -> None:
        """Forget the plan and the estimate (the next call starts from ``x_hat0``)."""
        super().reset()
        self.x_hat: FloatArray | None = None
        self.y_last: FloatArray | None = None
        self.u_last: FloatArray | None = None


class OutputFeedbackTubeMPC(Controller):
    """Tube MPC on a Luenberger estimate, for ``x+ = A x + B u + w``, ``y = C x + v`` (Mayne et al. 2006).

    The observer ``xhat+ = A xhat + B u + L (y - C xhat)`` has the estimation error ``xt = x - xhat`` with
    ``xt+ = (A - L C) xt + w - L v``, bounded by ``S_e``, the mRPI outer approximation for ``W + (-L) V``. The
    control error ``e = xhat - xbar`` of ``u = ubar + K (xhat - xbar)`` follows ``e+ = (A + B K) e + L (C xt + v)``,
    bounded by ``S_c`` (mRPI outer approximation for ``L C S_e + L V``; flat sets are thickened by 0.1% of their
    extent first, which only enlarges ``S_c``). The tube QP of :class:`TubeMPC` then runs at ``xhat`` with
    ``xhat - xbar_0 in S_c``, ``xbar_k in X - (S_e + S_c)``, ``ubar_k in U - K S_c`` and the terminal set the MPI
    of ``A + B K`` inside those. If ``x(0) - xhat(0)`` lies in ``S_e``, the true state meets X and U for every
    ``w in W``, ``v in V``, and the problem stays feasible.

    Parameters
    ----------
    model : LinearSystem
        Nominal model; ``C`` is the measurement matrix (and maps output constraints into X).
    disturbance : Polytope, Box or Zonotope
        W (process), bounded, the origin in its interior.
    noise : Polytope, Box or Zonotope
        V (measurement, dimension ny), bounded, containing the origin.
    horizon : int
        N >= 1.
    weights, constraints, K, on_failure, solver_options : as in :class:`TubeMPC`
        Cost weights, constraints, the feedback gain, the failure policy and DAQP settings.
    L : array_like, shape (nx, ny), optional
        Observer gain (``A - L C`` strictly stable); default the steady-state Kalman predictor gain for unit
        process and measurement covariances (the dual LQR).
    x_hat0 : array_like, shape (nx,), optional
        Initial estimate (default zeros); the guarantees assume ``x(0) - x_hat0`` in ``S_e``.
    epsilon : float, default 1e-4
        Accuracy of both mRPI approximations.

    Notes
    -----
    ``solve(y, u_prev=None)`` is one step of the loop: it first updates the estimate with the previous
    measurement and the previous input (``u_prev`` if given, else the controller's own last move), then plans
    at the new estimate. ``measures_outputs`` is True, so :func:`recede.simulate` passes measurements.

    The observer is written out here in predictor form rather than as a
    :class:`recede.estimation.LuenbergerObserver` (measurement-update form with ``M``, ``L = A M``): that one
    needs ``L = A M`` for some M (it fails for a singular A) and rounds differently (1 ulp per step).
    """

    measures_outputs = True

    __slots__ = ("_core", "L", "x_hat0", "estimation_error_set", "control_error_set", "tightened_state_set",
                 "tightened_input_set", "terminal_set", "_noise", "_D_c")
    _core: RobustCore
    _memory: ObserverMemory
    model, horizon, K, disturbance, constraint_sets, bounds, Qx, Ru, qp, layout, solver = robust_views()
    _summary, cost_terms = core_summary, core_cost_terms
    feasible_set, constraint_specs = core_feasible_set, tube_constraint_specs
    L: FloatArray
    x_hat0: FloatArray
    estimation_error_set: Polytope
    control_error_set: Polytope
    tightened_state_set: Polytope
    tightened_input_set: Polytope
    terminal_set: Polytope
    _noise: Any
    _D_c: Any

    def __init__(self, model: LinearSystem, disturbance: Any, noise: Any, horizon: int, *,
                 weights: Weights | None = None, constraints: Constraints | None = None, K: Any = None, L: Any = None,
                 x_hat0: Any = None, epsilon: float = 1e-4, on_failure: str = "raise",
                 solver_options: Mapping[str, Any] | None = None) -> None:
        setup = resolve_robust(_OWNER, model, disturbance, horizon, weights, constraints, K, interior=True)
        A, C = setup.A, setup.C
        nx, ny = A.shape[0], C.shape[0]
        V = check_disturbance(noise, ny, _OWNER, "noise", interior=False)
        if L is None:
            L_ = -dlqr(A.T, C.T, np.eye(nx), np.eye(ny))[0].T
        else:
            L_ = as_matrix(L, "L", owner=_OWNER, shape=(nx, ny), labels=("nx", "ny"))
        rho = float(np.max(np.abs(np.linalg.eigvals(A - L_ @ C))))
        if rho >= 1.0 - 1e-9:
            raise InvalidParameterError(
                f"The 'L' parameter of {_OWNER} must make A - L C strictly stable (observer xhat+ = A xhat + B u + "
                f"L (y - C xhat)); got spectral radius {rho:.6g}.")
        x0 = np.zeros(nx) if x_hat0 is None else as_vector(x_hat0, "x_hat0", owner=_OWNER, size=nx, label="nx")
        eps = as_float(epsilon, "epsilon", owner=_OWNER, minimum=0.0, strict=True)
        S_e = minimal_invariant_set(A - L_ @ C, _sum(setup.W, _image(-L_, V)), eps)
        D_c = _full(_sum(_image(L_ @ C, S_e), _image(L_, V)), nx)
        S_c = minimal_invariant_set(setup.A_K, D_c, eps)
        Xbar = nonempty(tighten(tighten(setup.X, S_e), S_c), "tightened state set X - (S_e + S_c)", _OWNER)
        Ubar = nonempty(tighten(setup.U, S_c, setup.K), "tightened input set U - K S_c", _OWNER)
        if setup.terminal_set is None:
            Xf = invariant_set(setup.A_K, admissible(Xbar, Ubar, setup.K), None, "terminal set", _OWNER)
        else:
            Xf = setup.terminal_set
        core = RobustCore(setup, tube_qp(setup, S_c, Xbar, Ubar, Xf), type(self).__name__,
                          keep_inaccurate=self.on_failure == "raise", solver_options=solver_options, free_initial=True)
        self._set(_core=core, L=L_, x_hat0=x0, estimation_error_set=S_e, control_error_set=S_c,
                  tightened_state_set=Xbar, tightened_input_set=Ubar, terminal_set=Xf, _noise=V, _D_c=D_c)

    def _new_memory(self) -> ObserverMemory:
        return ObserverMemory()

    noise: Any = view("_noise", "The measurement noise set V.")

    @property
    def estimate(self) -> FloatArray | None:
        """The estimate used at the last call (None before the first)."""
        x_hat = self._memory.x_hat
        return None if x_hat is None else x_hat.copy()

    @property
    def tightened(self) -> dict[str, Polytope]:
        """``{"x": X - (S_e + S_c), "u": U - K S_c, "terminal": Xf, "estimation_error": S_e,
        "control_error": S_c}``."""
        return {"x": self.tightened_state_set, "u": self.tightened_input_set, "terminal": self.terminal_set,
                "estimation_error": self.estimation_error_set, "control_error": self.control_error_set}

    # -- the per-step path ----------------------------------------------------------------------
    def solve(self, y: Any, *, r: Any = None, u_prev: Any = None, v: Any = None,  # type: ignore[override]
              **unknown: Any) -> Solution:
        """One loop step: update the estimate with the last measurement and input, then plan at it.

        Parameters
        ----------
        y : array_like, shape (ny,)
            The measurement at time t (used for the estimate at t+1).
        u_prev : array_like, shape (nu,), optional
            The input applied at t-1 (default: this controller's last move).
        r, v : None
            Must be None (regulation, no measured disturbance).

        Returns
        -------
        Solution
            The plan at the new estimate (``X`` is the nominal plan ``xbar``).
        """
        return Controller.solve(self, y, r=r, u_prev=u_prev, v=v, **unknown)

    def __call__(self, y: Any, *, r: Any = None, u_prev: Any = None, v: Any = None,  # type: ignore[override]
                 **unknown: Any) -> FloatArray:
        """The move after measuring ``y`` (``solve(y, ...).u`` without building the Solution), checked."""
        return Controller.__call__(self, y, r=r, u_prev=u_prev, v=v, **unknown)

    def _step(self, y: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        core = self._core
        owner = core.call_owner(detail)
        core.check_call(owner, r, v, u_prev)
        x_hat = core.state(self._advance(y, u_prev, owner), owner)
        step = core.report(core.backend.solve(x_hat, detail), Call(x_hat, x_hat, detail))
        if step.status is Status.OPTIMAL and step.u is not None:
            self._memory.u_last = step.u.copy()
        return step

    def _fallback(self, failed: Step, u_prev: Any) -> Step:
        step = self._core.fallback(failed, self._memory)
        if step.status is Status.FALLBACK and step.u is not None:
            self._memory.u_last = step.u.copy()
        return step

    def _advance(self, y: Any, u_prev: Any, owner: str) -> FloatArray:
        """The estimate for this step: the observer update with the last measurement and input."""
        obs, s = self._memory, self._core.setup
        y_ = np.asarray(y, dtype=np.float64)
        if y_.shape != (self.ny,) or not np.isfinite(y_).all():
            y_ = as_vector(y, "y", owner=owner, size=self.ny, label="ny")
        if obs.x_hat is None:
            x_hat = self.x_hat0.copy()
        else:
            u_used = obs.u_last if u_prev is None else as_vector(u_prev, "u_prev", owner=owner, size=self.nu,
                                                                   label="nu")
            if u_used is None:  # the last solve failed and no u_prev was given
                u_used = np.zeros(self.nu)
            assert obs.y_last is not None
            x_hat = s.A @ obs.x_hat + s.B @ u_used + self.L @ (obs.y_last - s.C @ obs.x_hat)
        obs.x_hat, obs.y_last = x_hat, y_.copy()
        return x_hat

    # -- the protocol ----------------------------------------------------------------------------
    def export(self) -> Export:
        """The tube QP in theta = the estimate ``x_hat``; ``extra["move"]`` maps its solution z to
        ``u = ubar_0 + K (x_hat - xbar_0)``; ``extra["observer"]`` holds the observer before it (``L``, ``x_hat0``:
        ``x_hat+ = A x_hat + B u + L (y - C x_hat)``, updated at each call with the previous y and u)."""
        return self._core.exported({"controller": self, "observer": {"L": self.L, "x_hat0": self.x_hat0}})

    def certificate(self) -> RobustCertificate:
        """LP checks: ``S_e`` and ``S_c`` robustly invariant for their error dynamics, the tightenings, and the
        terminal set invariant inside the tightened sets."""
        s, K, L = self._core.setup, self.K, self.L
        S_e, S_c = self.estimation_error_set, self.control_error_set
        Xb, Ub, Xf = self.tightened_state_set, self.tightened_input_set, self.terminal_set
        checks: tuple[Check, ...] = (
            invariance_check("S_e robustly invariant: (A - L C) S_e + W - L V inside S_e", S_e, s.A - L @ s.C,
                             _sum(s.W, _image(-L, self._noise))),
            invariance_check("S_c robustly invariant: (A + B K) S_c + L C S_e + L V inside S_c", S_c, s.A_K,
                             self._D_c),
            inclusion_check("state tightening: (X - S_e - S_c) + S_e + S_c inside X", [Xb, S_e, S_c], s.X),
            inclusion_check("input tightening: (U - K S_c) + K S_c inside U", [Ub, (S_c, K)], s.U),
            inclusion_check("terminal set inside the tightened state set", [Xf], Xb),
            invariance_check("terminal set invariant for A + B K with K Xf inside U - K S_c", Xf, s.A_K, None, Ub, K),
        )
        return RobustCertificate(_OWNER, checks)
