"""IntegralMPC: the notes' error-feedback route to offset-free tracking (Kwakernaak's integral states)."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..._controller import ConstraintSpec, Controller, CostTerms, Export, Memory, Step
from ..._docstrings import shared_doc
from ..._validate import as_vector, as_weight, check_measured, describe
from ...errors import DimensionError, InvalidParameterError
from ...estimation import EstimatorState, KalmanFilter, LuenbergerObserver, SteadyStateKalmanFilter
from ...systems import LinearSystem
from .._constraints import Constraints
from .._design import resolve_design
from .._weights import Weights
from ._linear import LinearMPC
from ._offset_free import (PLANT_VIEWS, _pad, _padded_constraints, applied_input, filtered_estimate, inner_step,
                           plant_constraint_specs, plant_cost_terms, reject_invariant_terminal)

FloatArray = NDArray[np.float64]

__all__ = ["IntegralMPC"]

_OWNER = "IntegralMPC"
_OBSERVERS = (SteadyStateKalmanFilter, KalmanFilter, LuenbergerObserver)


class _Memory(Memory):
    """Per-loop state: the last plan (Memory's), the integral, the filtered plant estimate and the last move."""

    __slots__ = ("nq", "q", "filtered", "u_last", "v_last")
    nq: int
    q: FloatArray  # q(t) = sum_{j < t} (y_m(j) - r_m(j))
    filtered: EstimatorState | None  # x(t|t) of the plant after the last call
    u_last: FloatArray | None
    v_last: FloatArray | None

    def __init__(self, nq: int) -> None:
        self.nq = nq
        super().__init__()

    def reset(self) -> None:
        super().reset()
        self.q = np.zeros(self.nq)
        self.filtered = self.u_last = self.v_last = None


@shared_doc
class IntegralMPC(Controller):
    """Offset-free MPC by error feedback: integrals of the measured outputs as extra states.

    The notes' "Error feedback" (Kwakernaak, 1972): the prediction model is extended with one
    integral state per measured output,

    .. math::

        x_{k+1} = A x_k + B u_k + B_v v_k, \\quad
        q_{k+1} = q_k + y_{m,k} - r_{m,k}, \\quad y_k = C x_k + D_v v_k,

    where ``y_m = C_m x + Dv_m v`` takes the measured rows, and the reference enters as a known
    signal held over the horizon (the notes carry it as the state ``r+ = r``; here it is a
    measured disturbance of the inner :class:`LinearMPC`, which is the same prediction). The
    cost is DESIGN.md's, with ``q_k' Qi q_k`` added for ``k = 1..N``. In closed loop the
    integral is driven by the *measured* outputs, so if the loop settles, ``q`` is constant and
    ``y_m = r_m`` exactly, whatever the model error or constant disturbance.

    Why a class of its own rather than a ``method=`` of :class:`OffsetFreeMPC`: the two routes
    share no design parameter beyond LinearMPC's. The disturbance-model route estimates the
    disturbance (``disturbance=``, the observer's noise on the augmented model); this one
    computes its extra states from measurements and needs an integral weight, and it also works
    with full state feedback (``observer=None``), where no observer exists at all.

    Parameters
    ----------
    .. shared:: plant_horizon
    integral_weight : array_like, optional
        ``Qi``, (nm, nm) symmetric PSD weight of the integral states (a vector is a diagonal, a
        scalar ``s I``); nm = len(measured). Default ``Qy_m / N``, the output weight of the measured
        outputs over the horizon (a heuristic that gave well-damped integral action on the notes'
        tracking and AFTI-16 examples; tune it: a larger ``Qi`` removes offsets faster).
    measured : sequence of int, optional
        Indices of the measured (and integrated) outputs; all outputs when omitted.
    observer : "kalman", None or an observer, default "kalman"
        How the plant state is obtained. ``"kalman"``: a :class:`SteadyStateKalmanFilter` on
        ``model`` with ``noise``, and ``solve`` takes measured outputs. None: full state feedback,
        ``solve`` takes the plant state and integrates ``y_m = C_m x + Dv_m v``. An observer
        (``SteadyStateKalmanFilter``, ``KalmanFilter`` or ``LuenbergerObserver`` built on a
        system of the model's sizes, with the same ``measured``) is used as given.
    noise : (Q, R), optional
        Covariances of the default Kalman filter: ``Q`` (nx, nx), ``R`` (nm, nm). Default
        ``Q = I``, ``R = I``.
    control_horizon : int, optional
        Number of free moves Nu (default N).
    weights : Weights, optional
        Weights given for the plant (``y``, ``u``, ``du`` unchanged; ``x`` padded with ``Qi``).
        ``terminal="lqr"`` is the DARE of the *extended* model ``(A_e, B_e)``, which is
        stabilisable when the plant is and has no transmission zero at z = 1 (it needs ``Ru``
        positive definite); a terminal matrix is given for the plant and padded with zeros.
    constraints : Constraints, optional
        Constraints given for the plant; ``x`` bounds and polytopes and a terminal Polytope are
        padded for the integral states (left free). ``terminal_set="mpi"`` is rejected.
    on_failure, u_ref : as in :class:`OffsetFreeMPC`
        The inner LinearMPC's failure policy (``"raise"`` or ``"fallback"``) and the target of the input weight
        (default zeros).

    Attributes
    ----------
    extended : LinearSystem
        The prediction model on ``[x; q]`` with measured disturbance ``[v; r_m]``.
    mpc : LinearMPC
        The inner controller on ``extended``.
    observer : observer or None
        The plant-state observer (None with full state feedback).
    Qi : ndarray
        The integral weight in use.
    measures_outputs : bool
        True when ``solve`` takes measured outputs (an observer is used), False for states.

    Raises
    ------
    InvalidParameterError
        A bad argument; integral action impossible (the plant has a transmission zero at z = 1
        from u to y_m, or fewer inputs than measured outputs: ``[[A - I, B], [C_m, 0]]`` does not
        have full row rank); no output weight and no ``integral_weight``.
    DimensionError
        A weight or observer that does not fit the model.

    Notes
    -----
    ``solve(y, r=, u_prev=, v=)``: (with an observer) time-update the estimate with ``u_prev``
    (the controller's own last move if omitted) unless it is the first call, measurement-update
    with ``y``; solve the inner LinearMPC at ``[x_hat; q(t)]`` with the measured disturbance
    ``[v; r_m]``; then integrate ``q(t+1) = q(t) + y_m(t) - r_m(t)`` with the *measured* ``y_m``.
    With an observer ``y`` is the measured outputs at time t, (ny,) (unmeasured entries ignored)
    or (len(measured),); without (``observer=None``) the plant state, (nx,). With an (Nr, ny)
    reference preview, ``r(t)`` is taken as its first row. The Solution is the inner LinearMPC's
    (its ``X`` holds ``[x; q]``). The integral and the estimate live in the controller; use one
    controller per loop, ``reset()`` to start a new one, and ``replace()`` for a fresh copy.
    Constraints that bind for long let ``q`` wind up (no anti-windup is applied).
    """

    __slots__ = ("model", "extended", "observer", "mpc", "measured", "Qi", "_Cm", "_Dvm")
    model: LinearSystem
    extended: LinearSystem
    observer: Any
    mpc: LinearMPC
    measured: tuple[int, ...]
    Qi: FloatArray
    _Cm: FloatArray
    _Dvm: FloatArray
    _memory: _Memory

    _parts: ClassVar[tuple[str, ...]] = ("mpc",)

    def __init__(self, model: LinearSystem, horizon: int, *, integral_weight: Any = None, measured: Any = None,
                 observer: Any = "kalman", noise: Any = None, control_horizon: int | None = None,
                 weights: Weights | None = None, constraints: Constraints | None = None, on_failure: str = "raise",
                 u_ref: Any = None) -> None:
        reject_invariant_terminal(constraints, _OWNER, "the integral states are unbounded")
        lqr = isinstance(weights, Weights) and isinstance(weights.terminal, str)
        # every design argument checked at the plant's sizes ("lqr" is resolved later, on the extended model)
        checked = weights.replace(terminal=None) if isinstance(weights, Weights) and lqr else weights
        plant = resolve_design(_OWNER, model, horizon, control_horizon, checked, constraints, 0,
                               u_ref, None)
        model = plant.model  # a python-control model read as a LinearSystem
        Ru = plant.problem.Ru
        if lqr and np.linalg.eigvalsh(Ru).min() <= 1e-12 * max(1.0, float(np.abs(Ru).max())):
            raise InvalidParameterError("Weights.terminal='lqr' needs Weights.u (Ru) symmetric positive definite; "
                                        f"got min eigenvalue {np.linalg.eigvalsh(Ru).min():.3g}.")
        indices = check_measured(measured, model.ny, _OWNER)
        rows = list(indices)
        nx, nm = model.nx, len(indices)
        Cm, Dvm = model.C[rows], model.Dv[rows]
        _check_integrable(model, Cm)
        Qy_m = plant.problem.Qy[np.ix_(rows, rows)]
        if integral_weight is None:
            if not np.any(Qy_m):
                raise InvalidParameterError(
                    f"{_OWNER} needs an integral_weight when the measured outputs {indices} have no output weight "
                    "(the default is Qy_m / N).")
            Qi = Qy_m / float(plant.horizon)
        else:
            Qi = as_weight(integral_weight, "integral_weight", owner=_OWNER, size=nm, label="len(measured)")
        if not np.any(Qi):
            raise InvalidParameterError(f"The 'integral_weight' of {_OWNER} is zero: the integral states would not "
                                        "enter the cost, and there would be no integral action.")
        extended = extended_model(model, indices)
        n = nx + nm
        Qx_e = np.zeros((n, n))
        Qx_e[:nx, :nx] = plant.problem.Qx
        Qx_e[nx:, nx:] = Qi
        given = plant.weights
        terminal: Any = "lqr" if lqr else (None if given.terminal is None else _pad(plant.problem.P, n))
        inner_weights = Weights(y=given.y, u=given.u, du=given.du, x=Qx_e, terminal=terminal)
        inner_constraints = _padded_constraints(plant.constraints, plant.problem.constraints, nx, n)
        inner = LinearMPC(extended, horizon, control_horizon=control_horizon, weights=inner_weights,
                          constraints=inner_constraints, on_failure=on_failure, u_ref=u_ref)
        obs = _observer(observer, noise, model, indices)
        self._set(model=model, extended=extended, observer=obs, mpc=inner, measured=indices, Qi=Qi, _Cm=Cm,
                  _Dvm=Dvm)

    def _new_memory(self) -> _Memory:
        return _Memory(len(self.measured))

    # -- sizes and views -------------------------------------------------------------------------
    @property
    def measures_outputs(self) -> bool:  # type: ignore[override]
        """True when ``solve`` takes measured outputs (an observer is used), False for plant states."""
        return self.observer is not None

    # horizon, control_horizon, bounds, Qy, Qx, Ru, Rdu, u_ref: the inner LinearMPC's, at the plant's sizes
    horizon, control_horizon, bounds, Qy, Qx, Ru, Rdu, u_ref = PLANT_VIEWS

    @property
    def integral(self) -> FloatArray:
        """The current integral ``q(t) = sum_{j<t} (y_m(j) - r_m(j))`` (zeros before the first call)."""
        return self._memory.q.copy()

    @property
    def estimate(self) -> FloatArray | None:
        """The filtered plant state ``x(t|t)`` after the last call; None before it (or without observer)."""
        filtered = self._memory.filtered
        return None if filtered is None else filtered.x.copy()

    # -- per-step path ---------------------------------------------------------------------------
    def _reference(self, r: Any) -> tuple[FloatArray, FloatArray | None]:
        """(r(t) of the measured outputs, the (Nr, ny) preview or None for a held reference)."""
        ny = self.ny
        if r is None:
            return np.zeros(len(self.measured)), None
        arr = np.asarray(r, dtype=np.float64) if not isinstance(r, (str, bytes)) else np.asarray(np.nan)
        if arr.shape == (ny,) or (arr.ndim == 0 and ny == 1):
            held = np.broadcast_to(arr, (ny,))
            if not np.all(np.isfinite(held)):
                raise InvalidParameterError(f"r of {_OWNER}.solve must be finite; got {describe(r)}.")
            return held[list(self.measured)].copy(), None
        if arr.ndim == 2 and arr.shape[1] == ny and arr.shape[0] >= 1:
            if not np.all(np.isfinite(arr)):
                raise InvalidParameterError(f"r of {_OWNER}.solve must be finite; got {describe(r)}.")
            return arr[0, list(self.measured)].copy(), arr
        raise DimensionError(f"r of {_OWNER}.solve must have shape ({ny},) or (rows, {ny}) with ny={ny}; "
                             f"got shape {arr.shape}.")

    def _disturbance_table(self, v: Any, r_now: FloatArray, preview: FloatArray | None) -> FloatArray:
        """Rows 0..N of the inner model's measured disturbance ``[v(t+k); r_m(t+k)]``."""
        N, nv = self.horizon, self.nv
        rows = list(self.measured)
        table = np.empty((N + 1, nv + len(rows)))
        if preview is None:
            table[:, nv:] = r_now
        else:
            table[0, nv:] = r_now
            ref = preview[:, rows]
            count = min(ref.shape[0], N)
            table[1: count + 1, nv:] = ref[:count]
            table[count + 1:, nv:] = ref[count - 1]
        if nv:
            if v is None:
                table[:, :nv] = 0.0
            else:
                arr = np.asarray(v, dtype=np.float64)
                if arr.shape == (nv,) or (arr.ndim == 0 and nv == 1):
                    table[:, :nv] = arr
                elif arr.ndim == 2 and arr.shape[1] == nv and arr.shape[0] >= 1:
                    count = min(arr.shape[0], N + 1)
                    table[:count, :nv] = arr[:count]
                    table[count:, :nv] = arr[count - 1]
                else:
                    raise DimensionError(f"v of {_OWNER}.solve must have shape ({nv},) or (rows, {nv}) with "
                                         f"nv={nv}; got shape {arr.shape}.")
        elif v is not None:
            raise InvalidParameterError(f"v was given to {_OWNER}.solve, but the model has no measured disturbance "
                                        "(nv = 0).")
        return table

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """Update the estimate with the measurement ``x`` (or take the state), the inner LinearMPC's step (its
        own failure policy applied) at ``[x_hat; q(t)]``, then integrate the error."""
        memory = self._memory
        nu, nv = self.nu, self.nv
        u_applied = applied_input(u_prev, nu, _OWNER)
        r_now, preview = self._reference(r)
        table = self._disturbance_table(v, r_now, preview)
        v_now = table[0, :nv] if nv else None
        filtered = None
        if self.observer is None:
            x_hat = as_vector(x, "x", owner=f"{_OWNER}.solve", size=self.nx, label="nx", broadcast=False)
            y_meas = self._Cm @ x_hat + (self._Dvm @ v_now if v_now is not None else 0.0)
        else:
            filtered = filtered_estimate(self.observer, memory, x, u_applied, v_now, nu)
            x_hat = filtered.x
            y_meas = self.observer._measurement(x, "update")
        step = inner_step(self.mpc, memory, np.concatenate([x_hat, memory.q]), r, u_applied, table, detail,
                          filtered, v_now)
        memory.q = memory.q + y_meas - r_now
        return step

    # -- the protocol ------------------------------------------------------------------------------
    def cost_terms(self) -> CostTerms:
        """The inner LinearMPC's quadratic cost at the plant's sizes: ``Qy``, ``Ru``, ``Rdu``, and the plant
        blocks of ``Qx`` and ``P`` (the integral weight ``Qi`` on the controller's own states is left out):
        what the closed loop of the plant is judged against."""
        return plant_cost_terms(self.mpc.design.cost_terms("quadratic"), self.nx)

    def constraint_specs(self) -> tuple[ConstraintSpec, ...]:
        """The inner LinearMPC's constraints at the plant's sizes (the integral states are free)."""
        return plant_constraint_specs(self.mpc.constraint_specs(), self.nx)

    def export(self) -> Export:
        """The inner LinearMPC's export (its QP over theta at ``[x_hat; q]``, the reference entering as the measured
        disturbance ``[v; r_m]``), with the integral action in ``extra``: ``"extended"`` (the model on ``[x; q]``),
        ``"integrator"`` (``(C_m, Dv_m)``: ``q+ = q + C_m x + Dv_m v - r_m``), ``"integral_weight"`` (``Qi``),
        ``"measured"`` (the integrated output rows) and ``"observer"`` (the plant-state observer, None with state
        feedback; its gain ``M`` is a constant for SteadyStateKalmanFilter and LuenbergerObserver)."""
        inner = self.mpc.export()
        return dataclasses.replace(inner, extra={**inner.extra, "extended": self.extended,
                                                 "integrator": (self._Cm, self._Dvm), "integral_weight": self.Qi,
                                                 "measured": self.measured, "observer": self.observer})

    def _summary(self) -> str:
        kind = "state feedback" if self.observer is None else type(self.observer).__name__
        return (f"nx={self.nx}, nq={len(self.measured)}, nu={self.nu}, ny={self.ny}, nv={self.nv}, "
                f"measured={self.measured}, horizon={self.horizon}, control_horizon={self.control_horizon}, "
                f"observer={kind}, on_failure={self.on_failure!r}")


def extended_model(model: LinearSystem, measured: tuple[int, ...]) -> LinearSystem:
    """The prediction model on ``[x; q]``: ``q+ = q + C_m x + Dv_m v - r_m``, measured disturbance ``[v; r_m]``."""
    rows = list(measured)
    nx, nm = model.nx, len(rows)
    Cm, Dvm = model.C[rows], model.Dv[rows]
    A_e = np.block([[model.A, np.zeros((nx, nm))], [Cm, np.eye(nm)]])
    B_e = np.vstack([model.B, np.zeros((nm, model.nu))])
    C_e = np.hstack([model.C, np.zeros((model.ny, nm))])
    Bv_e = np.block([[model.Bv, np.zeros((nx, nm))], [Dvm, -np.eye(nm)]])
    Dv_e = np.hstack([model.Dv, np.zeros((model.ny, nm))])
    names = model.names
    y_names = [names["y"][i] for i in rows]
    return LinearSystem(A_e, B_e, C_e, dt=model.dt, Bv=Bv_e, Dv=Dv_e,
                        names={"x": tuple(names["x"]) + tuple(f"q_{y}" for y in y_names), "u": names["u"],
                               "y": names["y"], "v": tuple(names.get("v", ())) + tuple(f"r_{y}" for y in y_names)})


def _check_integrable(model: LinearSystem, Cm: FloatArray) -> None:
    """Integral action needs ``[[A - I, B], [C_m, 0]]`` of full row rank (no zero at z = 1, nu >= nm)."""
    nx, nm = model.nx, Cm.shape[0]
    M = np.block([[model.A - np.eye(nx), model.B], [Cm, np.zeros((nm, model.nu))]])
    scale = max(1.0, float(np.linalg.norm(M, 2)))
    sigma = np.linalg.svd(M, compute_uv=False)
    if sigma.size < nx + nm or sigma[nx + nm - 1] < 1e-9 * scale:
        raise InvalidParameterError(
            f"{_OWNER} cannot give integral action on the measured outputs: [[A - I, B], [C_m, 0]] has rank "
            f"below nx + len(measured) = {nx + nm} (the plant has a transmission zero at z = 1 from u to y_m, or "
            f"fewer inputs (nu={model.nu}) than measured outputs), so no constant input holds y_m at an arbitrary "
            "reference. Integrate fewer outputs (measured=...).")


def _observer(observer: Any, noise: Any, model: LinearSystem, measured: tuple[int, ...]) -> Any:
    if observer is None:
        if noise is not None:
            raise InvalidParameterError(f"The 'noise' parameter of {_OWNER} is for the default Kalman filter; it has "
                                        "no meaning with observer=None (state feedback).")
        return None
    if isinstance(observer, str):
        if observer != "kalman":
            raise InvalidParameterError(f"The 'observer' parameter of {_OWNER} must be 'kalman', None or an observer; "
                                        f"got {observer!r}.")
        if noise is None:
            Q, R = np.eye(model.nx), np.eye(len(measured))
        elif isinstance(noise, (tuple, list)) and len(noise) == 2:
            Q, R = noise
        else:
            raise InvalidParameterError(f"The 'noise' parameter of {_OWNER} must be a pair (Q, R) of covariances "
                                        f"(Q for the nx={model.nx} states, R for the measured outputs); got "
                                        f"{describe(noise)}.")
        return SteadyStateKalmanFilter(model, Q, R, measured=measured)
    if not isinstance(observer, _OBSERVERS):
        raise InvalidParameterError(f"The 'observer' parameter of {_OWNER} must be 'kalman', None or a "
                                    "SteadyStateKalmanFilter, KalmanFilter or LuenbergerObserver; got "
                                    f"{describe(observer)}.")
    if noise is not None:
        raise InvalidParameterError(f"The 'noise' parameter of {_OWNER} is for the default Kalman filter; the given "
                                    "observer has its own gain.")
    system = observer.system
    if (system.nx, system.nu, system.ny, system.nv) != (model.nx, model.nu, model.ny, model.nv):
        raise DimensionError(
            f"The observer given to {_OWNER} is built on a system with nx={system.nx}, nu={system.nu}, "
            f"ny={system.ny}, nv={system.nv}; the model has nx={model.nx}, nu={model.nu}, ny={model.ny}, "
            f"nv={model.nv}.")
    if tuple(observer.measured) != measured:
        raise InvalidParameterError(f"The observer given to {_OWNER} measures outputs {observer.measured} but the "
                                    f"controller integrates {measured}; build both with the same measured=.")
    return observer
