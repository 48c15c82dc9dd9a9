"""OffsetFreeMPC: the notes' output-integrator scheme (disturbance model + Kalman filter + LinearMPC)."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, CostTerms, Export, Memory, Step
from ..._docstrings import shared_doc
from ..._validate import as_vector, describe
from ...errors import InvalidParameterError
from ...estimation import (DisturbanceModel, EstimatorState, SteadyStateKalmanFilter, augment,
                          output_disturbance_model)
from ...qp import Status
from ...sets import Polytope
from ...systems import LinearSystem
from .._constraints import Constraints
from .._design import resolve_design
from .._weights import Weights
from ._linear import LinearMPC

FloatArray = NDArray[np.float64]

__all__ = ["OffsetFreeMPC"]

_OWNER = "OffsetFreeMPC"
_STATE_NOISE = 1e-2  # default process-noise variance of each plant state
_DISTURBANCE_NOISE = 1.0  # default process-noise variance of each disturbance (and noise-model) state


def _inner_view(name: str, doc: str) -> Any:
    return property(lambda self: getattr(self.mpc, name), doc=doc)


def _plant_bounds(self: Any) -> dict[str, tuple[FloatArray, FloatArray]]:
    out = self.mpc.bounds
    lo, hi = out["x"]
    out["x"] = (lo[: self.nx], hi[: self.nx])
    return out


#: The views of a controller built around an inner LinearMPC ``mpc`` on a model that extends the plant's state
#: (OffsetFreeMPC's disturbances, IntegralMPC's integrals): ``horizon``, ``control_horizon``, ``bounds``, ``Qy``,
#: ``Qx``, ``Ru``, ``Rdu``, ``u_ref``, at the plant's sizes (the state bounds and ``Qx`` cut to the first ``nx``).
PLANT_VIEWS = (
    _inner_view("horizon", "Prediction horizon N."),
    _inner_view("control_horizon", "Number of free moves Nu."),
    property(_plant_bounds, doc="Resolved bounds at the plant's sizes (``mpc.bounds['x']`` covers the extra "
                                "states too, infinite there); ``simulate`` checks the plant's trajectory against "
                                "these."),
    _inner_view("Qy", "Output weight."),
    property(lambda self: self.mpc.Qx[: self.nx, : self.nx],
             doc="State weight of the plant states (``mpc.Qx`` weighs the extra states too)."),
    _inner_view("Ru", "Input weight."),
    _inner_view("Rdu", "Input-increment weight."),
    _inner_view("u_ref", "Target of the input weight."),
)


class _Estimate(Memory):
    """Per-loop state: the last plan (Memory's), the filtered augmented estimate and what the next time update
    needs."""

    __slots__ = ("filtered", "u_last", "v_last")
    filtered: EstimatorState | None  # x(t|t) of the augmented model after the last call
    u_last: FloatArray | None  # the move computed at the last call (if u_prev is not given)
    v_last: FloatArray | None  # v(t) of the last call, for the time update

    def reset(self) -> None:
        super().reset()
        self.filtered = self.u_last = self.v_last = None


@shared_doc
class OffsetFreeMPC(Controller):
    """Offset-free output-feedback MPC: output integrators, a steady-state Kalman filter and LinearMPC.

    The notes' scheme ("Output Integrators", "Integrators and steady-state offsets"): the plant
    model is augmented with integrating disturbances, ``x+ = A x + B u + Bv v + Bd d``, ``d+ = d``,
    ``y = C x + Dv v + Dd d``; a steady-state Kalman filter on the augmented model estimates
    ``[x; d]`` from the measured outputs, and a :class:`LinearMPC` on the augmented model plans
    from the filtered estimate. The observer drives ``y_m - (C x_hat + Dd d_hat)`` to zero, the
    MPC drives ``C x_hat + Dd d_hat`` to ``r``, so in a steady state ``y = r`` despite constant
    disturbances and model mismatch (when the steady state is reachable within the constraints).

    Parameters
    ----------
    .. shared:: plant_horizon
    disturbance : DisturbanceModel, optional
        The disturbance model; ``output_disturbance_model(model, measured)`` when omitted (one
        integrator per measured output, input integrators where an output one is undetectable).
    noise : (Q, R), optional
        Covariances for the Kalman filter: ``Q`` (nx + nxd + nxm square) of the augmented state,
        ``R`` of the measured outputs. Default ``Q = blockdiag(1e-2 I_nx, I_{nxd+nxm})``,
        ``R = I``: the disturbance is assumed to move much more than the plant states, which gives
        a fast disturbance estimate (integral action) and a filter that trusts the model.
    measured : sequence of int, optional
        Indices of the measured outputs; all outputs when omitted.
    control_horizon : int, optional
        Number of free moves Nu (default N).
    weights : Weights, optional
        Weights given for the plant: ``y``, ``u``, ``du`` act unchanged (the augmented ``C``
        includes the disturbance, so ``y`` is the disturbed output); ``x`` and a terminal matrix
        are padded with zeros for the disturbance states. ``terminal="lqr"`` uses the plant's DARE
        (``P_dare - Qx - C' Qy C`` for ``(A, B)``), padded with zeros: the augmented model is not
        stabilisable (the integrators are uncontrollable), so its own DARE has no solution.
    constraints : Constraints, optional
        Constraints given for the plant: ``x`` bounds are padded with infinite bounds, ``x``
        polytopes and a terminal Polytope with zero columns for the disturbance states.
        ``terminal_set="mpi"`` is rejected (the plant's invariant set ignores the disturbance).
    on_failure : {"raise", "fallback"}
        Failure policy of the inner LinearMPC.
    u_ref : array_like, optional
        Target of the input weight (default zeros).

    Attributes
    ----------
    disturbance : DisturbanceModel
        The disturbance model in use.
    augmented : LinearSystem
        ``augment(model, disturbance)``, the prediction and observer-design model.
    observer : SteadyStateKalmanFilter
        The filter on the augmented model.
    mpc : LinearMPC
        The inner controller on the augmented model.
    measures_outputs : bool
        Always True: ``solve`` takes measured outputs, not states (``simulate`` reads this).

    Raises
    ------
    InvalidParameterError
        A bad argument, an undetectable augmented model, ``terminal_set="mpi"``, or a noise
        pair that is not ``(Q, R)``.
    DimensionError
        The disturbance model or the covariances do not fit the model.
    UnknownParameterError
        An unknown keyword argument.

    Notes
    -----
    Each ``solve(y, r=, u_prev=, v=)``: ``y`` is the measured outputs at time t, (ny,) (unmeasured
    entries ignored) or (len(measured),). Unless it is the first call, time-update the estimate with
    ``u_prev`` (the input applied at t-1; the controller's own last move if omitted) and the
    previous ``v``; measurement-update with ``y``; solve the inner LinearMPC at the filtered
    augmented state (its Solution, whose ``X`` holds augmented states). The first call
    measurement-updates the prior ``[x; d] = 0``. The estimate lives in the controller; use one
    controller per loop, ``reset()`` to start a new one, and ``replace()`` for a fresh copy.
    """

    __slots__ = ("model", "disturbance", "augmented", "observer", "mpc", "measured")
    model: LinearSystem
    disturbance: DisturbanceModel
    augmented: LinearSystem
    observer: SteadyStateKalmanFilter
    mpc: LinearMPC
    measured: tuple[int, ...]
    _memory: _Estimate

    measures_outputs: ClassVar[bool] = True
    _parts: ClassVar[tuple[str, ...]] = ("mpc",)

    def __init__(self, model: LinearSystem, horizon: int, *, disturbance: DisturbanceModel | None = None,
                 noise: Any = None, measured: Any = None, control_horizon: int | None = None,
                 weights: Weights | None = None, constraints: Constraints | None = None, on_failure: str = "raise",
                 u_ref: Any = None) -> None:
        reject_invariant_terminal(constraints, _OWNER, "the plant's invariant set ignores the disturbance states")
        # check every design argument at the plant's sizes (and get Qx, P and the resolved sets)
        plant = resolve_design(_OWNER, model, horizon, control_horizon, weights, constraints, 0,
                               u_ref, None)
        model = plant.model  # a python-control model read as a LinearSystem
        if disturbance is None:
            disturbance = output_disturbance_model(model, measured)
        elif not isinstance(disturbance, DisturbanceModel):
            raise InvalidParameterError(
                f"The 'disturbance' parameter of {_OWNER} must be a DisturbanceModel; got {describe(disturbance)}.")
        aug = augment(model, disturbance, measured=measured)
        Q, R = _noise(noise, model.nx, aug.nx)
        observer = SteadyStateKalmanFilter(aug, Q, R, measured=measured)
        inner = LinearMPC(aug, horizon, control_horizon=control_horizon,
                          weights=_padded_weights(plant.weights, plant.problem.Qx, plant.problem.P, aug.nx),
                          constraints=_padded_constraints(plant.constraints, plant.problem.constraints, model.nx,
                                                          aug.nx),
                          on_failure=on_failure, u_ref=u_ref)
        self._set(model=model, disturbance=disturbance, augmented=aug, observer=observer, mpc=inner,
                  measured=observer.measured)

    def _new_memory(self) -> _Estimate:
        return _Estimate()

    # -- sizes and views -------------------------------------------------------------------------
    @property
    def nx(self) -> int:
        """Number of plant states (the estimate has ``augmented.nx``)."""
        return int(self.model.nx)

    # horizon, control_horizon, bounds, Qy, Qx, Ru, Rdu, u_ref: the inner LinearMPC's, at the plant's sizes
    horizon, control_horizon, bounds, Qy, Qx, Ru, Rdu, u_ref = PLANT_VIEWS

    @property
    def estimate(self) -> FloatArray | None:
        """The current filtered augmented state ``[x; x_d; x_m](t|t)``; None before the first call."""
        filtered = self._memory.filtered
        return None if filtered is None else filtered.x.copy()

    # -- per-step path ---------------------------------------------------------------------------
    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """Time- and measurement-update the estimate with ``x`` (the measured outputs), then the inner
        LinearMPC's step (its own failure policy applied) at the filtered augmented state."""
        nu, nv = self.nu, self.nv
        u_applied = applied_input(u_prev, nu, _OWNER)
        v_now = None
        if nv:
            v_now = np.zeros(nv) if v is None else np.atleast_2d(np.asarray(v, dtype=np.float64))[0]
        filtered = filtered_estimate(self.observer, self._memory, x, u_applied, v_now, nu)
        return inner_step(self.mpc, self._memory, filtered.x, r, u_applied, v, detail, filtered, v_now)

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms:
        """The inner LinearMPC's quadratic cost at the plant's sizes (``Qx`` and ``P`` without the zero rows
        and columns of the disturbance states): what the closed loop of the plant is judged against."""
        return plant_cost_terms(self.mpc.design.cost_terms("quadratic"), self.nx)

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """The inner LinearMPC's constraints at the plant's sizes (state bounds, polytopes and the terminal set
        without the disturbance states, which are free)."""
        return plant_constraint_specs(self.mpc.constraint_specs(), self.nx)

    def export(self) -> Export:
        """The inner LinearMPC's export (its QP over theta at the augmented state), with the observer in
        ``extra``: ``"observer"`` (the SteadyStateKalmanFilter), ``"augmented"`` (its model),
        ``"kalman_gain"`` (the innovation gain M, ``x(t|t) = x(t|t-1) + M (y_m - C_m x(t|t-1))``),
        ``"measured"`` (the measured output rows) and ``"disturbance"`` (the DisturbanceModel)."""
        inner = self.mpc.export()
        obs = self.observer
        return dataclasses.replace(inner, extra={**inner.extra, "observer": obs, "augmented": self.augmented,
                                                 "kalman_gain": obs.M, "measured": self.measured,
                                                 "disturbance": self.disturbance})

    def _summary(self) -> str:
        d = self.disturbance
        return (f"nx={self.nx}, nxd={d.nxd}, nxm={d.nxm}, nu={self.nu}, ny={self.ny}, nv={self.nv}, "
                f"measured={self.measured}, horizon={self.horizon}, control_horizon={self.control_horizon}, "
                f"on_failure={self.on_failure!r}")


def reject_invariant_terminal(constraints: Any, owner: str, why: str) -> None:
    """Reject ``terminal_set="mpi"`` for a controller on an augmented model (``why`` says what it would miss)."""
    if isinstance(constraints, Constraints) and isinstance(constraints.terminal_set, str):
        raise InvalidParameterError(f"terminal_set='mpi' is not supported by {owner}: {why}. Pass a Polytope for the "
                                    "plant states (it is padded) or omit it.")


def applied_input(u_prev: Any, nu: int, owner: str) -> FloatArray | None:
    """``u_prev`` checked as the input applied at t-1, or None when omitted."""
    if u_prev is None:
        return None
    return as_vector(u_prev, "u_prev", owner=f"{owner}.solve", size=nu, label="nu", broadcast=nu == 1)


def filtered_estimate(observer: Any, memory: Any, y: Any, u_applied: FloatArray | None, v_now: FloatArray | None,
                      nu: int) -> EstimatorState:
    """``x(t|t)``: the observer's prior at the first call (``memory.filtered`` None), else the last estimate
    time-updated with the input applied (``memory.u_last``, the controller's own last move, when ``u_prev`` is
    omitted) and ``memory.v_last``; then measurement-updated with ``y`` and ``v_now``."""
    if memory.filtered is None:
        prior = observer.initial_state()
    else:
        u_used = u_applied if u_applied is not None else memory.u_last
        prior = observer.predict(memory.filtered, np.zeros(nu) if u_used is None else u_used, v=memory.v_last)
    return observer.update(prior, y, v=v_now)


def inner_step(inner: LinearMPC, memory: Any, x_inner: FloatArray, r: Any, u_applied: FloatArray | None, v: Any,
               detail: bool, filtered: EstimatorState | None, v_now: FloatArray | None) -> Step:
    """The inner LinearMPC's step at ``x_inner`` (its own failure policy applied); ``memory`` keeps the estimate,
    the move made (``u_applied`` when the step gave none) and ``v_now`` for the next time update. A step without
    predictions gets NaN ones of the inner model's sizes."""
    step = inner._policy.settle(inner, inner._step(x_inner, r, u_applied, v, detail), u_applied)
    memory.filtered = filtered
    usable = step.status is Status.OPTIMAL or step.status is Status.FALLBACK
    memory.u_last = step.u.copy() if usable and step.u is not None else u_applied
    memory.v_last = v_now
    if detail and step.predict is None:
        step = step._replace(predict=inner.design.prediction.of(None, step.context))
    return step


def plant_cost_terms(inner: CostTerms, n: int) -> CostTerms:
    """An augmented model's cost terms restricted to its first ``n`` (plant) states: ``Qx``, ``P`` and ``x_ref``
    cut to the plant block, blocks that are then zero left out."""
    weights = {}
    for name, W in inner.weights.items():
        W = W[:n, :n] if name in ("Qx", "P") else W
        if np.any(W):
            weights[name] = W
    return CostTerms(inner.kind, weights, inner.u_ref, None if inner.x_ref is None else inner.x_ref[:n])


def plant_constraint_specs(specs: tuple[ConstraintSpec, ...], n: int) -> tuple[ConstraintSpec, ...]:
    """An augmented model's constraints on its first ``n`` (plant) states: the extra states are free (infinite
    bounds, zero columns), so the state bounds, polytopes and terminal set are cut to the plant's."""
    out = []
    for spec in specs:
        if spec.signal in ("x", "x_N"):
            spec = dataclasses.replace(
                spec, lo=None if spec.lo is None else spec.lo[:n], hi=None if spec.hi is None else spec.hi[:n],
                set=None if spec.set is None else Polytope(spec.set.A[:, :n], spec.set.b))
        out.append(spec)
    return tuple(out)


def _noise(noise: Any, nx: int, n_aug: int) -> tuple[Any, Any]:
    """The (Q, R) pair: given, or the documented defaults (sizes are checked by the filter)."""
    if noise is None:
        Q = np.diag(np.concatenate([np.full(nx, _STATE_NOISE), np.full(n_aug - nx, _DISTURBANCE_NOISE)]))
        return Q, 1.0
    if isinstance(noise, (str, bytes)) or not isinstance(noise, (tuple, list)) or len(noise) != 2:
        raise InvalidParameterError(
            f"The 'noise' parameter of {_OWNER} must be a pair (Q, R) of covariances (Q for the nx_aug={n_aug} "
            f"augmented states, R for the measured outputs); got {describe(noise)}.")
    return noise[0], noise[1]


def _pad(M: FloatArray, n: int) -> FloatArray:
    out = np.zeros((n, n))
    out[: M.shape[0], : M.shape[1]] = M
    return out


def _padded_weights(weights: Weights, Qx: FloatArray, P: FloatArray, n: int) -> Weights:
    return Weights(y=weights.y, u=weights.u, du=weights.du,
                   x=None if weights.x is None else _pad(Qx, n),
                   terminal=None if weights.terminal is None else _pad(P, n))


def _padded_polytope(poly: Polytope, n: int) -> Polytope:
    G = np.zeros((poly.A.shape[0], n))
    G[:, : poly.A.shape[1]] = poly.A
    return Polytope(G, np.asarray(poly.b, dtype=np.float64))


def _padded_constraints(given: Constraints, resolved: Any, nx: int, n: int) -> Constraints:
    """The plant's constraints with the disturbance states free (infinite bounds, zero columns)."""
    if "x" in resolved.polytopes:
        x: Any = _padded_polytope(resolved.polytopes["x"], n)
    elif given.x is not None:
        lo, hi = resolved.bounds["x"]
        x = (np.concatenate([lo, np.full(n - nx, -np.inf)]), np.concatenate([hi, np.full(n - nx, np.inf)]))
    else:
        x = None
    soft: dict[str, Any] = {}
    for key, spec in given.soft.items():
        v_min, v_max = spec.v_min, spec.v_max
        if key == "x":  # vectors of the plant's size: the (unbounded) disturbance sides stay hard
            v_min, v_max = (value if np.size(value) == 1 else np.concatenate([np.ravel(value), np.zeros(n - nx)])
                            for value in (v_min, v_max))
        soft[key] = {"rho": spec.rho, "v_min": v_min, "v_max": v_max}
    terminal = resolved.terminal_set
    return Constraints(u=given.u, du=given.du, y=given.y, x=x, soft=soft or None,
                       terminal_set=None if terminal is None else _padded_polytope(terminal, n))
