"""Closed-loop simulation of a controller against a (possibly different) linear plant."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .._validate import as_bounds, as_int, as_matrix, as_vector, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError, RecedeError, SolverError
from ..qp import Status
from ..systems import as_linear_system, is_control_model
from ._constraint_rows import JUDGED
from ._loop import closed_loop
from ._result import SimulationResult

__all__ = ["simulate", "controller_cost", "controller_bounds"]

FloatArray = NDArray[np.float64]
_OWNER = "simulate"
_WEIGHT_NAMES = ("Qy", "Qx", "Ru", "Rdu")


class _Controller(Protocol):
    """What simulate needs from a controller: ``solve`` returning a Solution-like object."""

    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None) -> Any: ...


def _frozen(arr: FloatArray) -> FloatArray:
    arr.flags.writeable = False
    return arr


def _signal_table(value: Any, name: str, dim: int, rows: int, dt: float, owner: str = _OWNER) -> FloatArray:
    """Rows 0..rows-1 of a signal given as None, a constant, a table over time or a function of t.

    A table shorter than ``rows`` holds its last row; a function is called with t = k * dt seconds.
    """
    if value is None:
        return np.zeros((rows, dim))
    if callable(value):
        table = np.empty((rows, dim))
        for k in range(rows):
            table[k] = as_vector(value(k * dt), f"{name}(t={k * dt:g})", owner=owner, size=dim,
                                 label=f"n{name[0]}")
        return table
    if isinstance(value, (str, bytes)):
        raise InvalidParameterError(
            f"{name} of {owner} must be None, a vector, a (steps, {dim}) array or a function of "
            f"t in seconds; got {describe(value)}."
        )
    arr = np.asarray(value, dtype=np.float64) if not isinstance(value, np.ndarray) else value
    if arr.ndim == 0 or (arr.ndim == 1 and arr.shape[0] == dim):
        row = as_vector(arr, name, owner=owner, size=dim, label=f"n{name[0]}")
        return np.tile(row, (rows, 1))
    if arr.ndim == 1 and dim == 1:
        arr = arr.reshape(-1, 1)
    table = as_matrix(arr, name, owner=owner, shape=(None, dim), labels=("steps", f"n{name[0]}"))
    if table.shape[0] == 0:
        raise DimensionError(f"{name} of {owner} must have at least one row; got shape {table.shape}.")
    if table.shape[0] >= rows:
        return table[:rows].copy()
    return np.vstack([table, np.tile(table[-1], (rows - table.shape[0], 1))])


def _disturbance(value: Any, steps: int, nx: int) -> Callable[[int, FloatArray], FloatArray]:
    """Process disturbance w_t as a function of (t index, x_t)."""
    if value is None:
        zero = np.zeros(nx)
        return lambda t, x: zero
    if callable(value):
        def call(t: int, x: FloatArray) -> FloatArray:
            return as_vector(value(t, x), f"w(t={t}, x)", owner=_OWNER, size=nx, label="nx")
        return call
    table = as_matrix(value, "w", owner=_OWNER, shape=(None, nx), labels=("steps", "nx"))
    if table.shape[0] < steps:
        raise DimensionError(
            f"w of {_OWNER} must have at least steps={steps} rows (one per step); "
            f"got shape {table.shape}."
        )
    return lambda t, x: table[t]


def _noise(value: Any, steps: int, size: int, what: str) -> Callable[[int, FloatArray], FloatArray] | None:
    """Measurement noise added to what the controller sees, as a function of (t index, signal)."""
    if value is None:
        return None
    if callable(value):
        def call(t: int, seen: FloatArray) -> FloatArray:
            return as_vector(value(t, seen.copy()), f"noise(t={t}, {what})", owner=_OWNER, size=size,
                             label=f"n{what}")
        return call
    table = as_matrix(value, "noise", owner=_OWNER, shape=(None, size), labels=("steps + 1", f"n{what}"))
    if table.shape[0] < steps:
        raise DimensionError(
            f"noise of {_OWNER} must have at least steps={steps} rows (one per measurement; steps + 1 "
            f"with the final sample); got shape {table.shape}.")
    return lambda t, seen: table[t]


def _dimension(controller: Any, attribute: str, plant_value: int, what: str) -> int:
    value = getattr(controller, attribute, plant_value)
    if not isinstance(value, (int, np.integer)):
        return plant_value
    if what and value != plant_value:
        raise DimensionError(
            f"The controller has {attribute}={value} but the plant has {attribute}={plant_value}; "
            f"{what}."
        )
    return int(value)


def controller_cost(controller: Any, nu: int) -> tuple[str | None, dict[str, FloatArray]]:
    """``(kind, weights)`` of the cost the controller optimises, from its ``cost_terms()`` (the protocol):
    kind ``"quadratic"``, ``"1-norm"``, ``"inf-norm"``, or None when its cost is of none of these forms (no
    closed-loop cost is then computed); weights ``Qy``, ``Qx``, ``Ru``, ``Rdu`` as present and ``u_ref``.
    A controller without ``cost_terms`` (a foreign object) may expose those weights as attributes."""
    read = getattr(controller, "cost_terms", None)
    if callable(read):
        terms = read()
        if terms is None:
            return None, {}
        kind, source, u_ref = terms.kind, terms.weights, terms.u_ref
    else:
        kind, source, u_ref = "quadratic", {k: getattr(controller, k, None) for k in _WEIGHT_NAMES}, \
            getattr(controller, "u_ref", None)
    weights = {key: _frozen(np.array(source[key], dtype=np.float64, ndmin=2))
               for key in _WEIGHT_NAMES if source.get(key) is not None}
    if u_ref is not None and np.size(u_ref) == nu:
        weights["u_ref"] = _frozen(np.array(u_ref, dtype=np.float64).reshape(nu))
    return kind, weights


def controller_bounds(controller: Any, sizes: dict[str, int]) -> dict[str, tuple[FloatArray, FloatArray]]:
    """Per signal (``u``, ``du``, ``y``, ``x``), the bounds a closed loop is judged against: from the hard,
    soft and chance bounds of the controller's ``constraint_specs()`` (infinite for a signal without any
    once the controller has some), else from a ``bounds`` mapping of a foreign object."""
    read = getattr(controller, "constraint_specs", None)
    if callable(read):
        specs = [s for s in read() if s.kind in JUDGED and s.signal in sizes and s.lo is not None]
        if not specs:
            return {}
        result = {}
        for signal, n in sizes.items():
            lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
            for spec in (s for s in specs if s.signal == signal and np.size(s.lo) == n):
                lo = np.maximum(lo, np.asarray(spec.lo, dtype=np.float64).reshape(n))
                hi = np.minimum(hi, np.asarray(spec.hi, dtype=np.float64).reshape(n))
            result[signal] = (_frozen(lo), _frozen(hi))
        return result
    raw = getattr(controller, "bounds", None)
    if not isinstance(raw, dict):
        return {}
    result = {}
    for key, pair in raw.items():
        lo = _frozen(np.array(pair[0], dtype=np.float64).reshape(-1))
        hi = _frozen(np.array(pair[1], dtype=np.float64).reshape(-1))
        result[str(key)] = (lo, hi)
    return result



def _check_solution(solution: Any, t: int, dt: float) -> None:
    """Raise InfeasibleError / SolverError naming the step when the move cannot be applied."""
    if solution.usable:
        return
    where = f"simulate: the controller failed at step {t} (t = {t * dt:g} s) with status " \
            f"{solution.status.name}"
    try:
        solution.raise_for_status()
    except RecedeError as exc:
        raise type(exc)(f"{where}: {exc}") from exc
    raise SolverError(f"{where}: {getattr(solution, 'message', '')}")


@checked_keywords
def simulate(
    plant: Any,
    controller: _Controller,
    x0: Any,
    steps: int,
    *,
    r: Any = None,
    v: Any = None,
    w: Any = None,
    u0: Any = None,
    preview: bool = False,
    actuator_limits: Any = None,
    noise: Any = None,
) -> SimulationResult:
    """Simulate a controller in closed loop with a linear plant, with full state feedback.

    At each step ``t = 0..steps-1``: ``y_t = plant.output(x_t, v=v_t)``; the controller solves
    ``controller.solve(x_t, r=..., u_prev=u_{t-1}, v=...)``; its move, clipped to
    ``actuator_limits`` if given, is applied: ``x_{t+1} = plant.step(x_t, u_t, w=w_t, v=v_t)``.
    ``u_prev`` is the controller's own previous (commanded) move, so that a saturating actuator
    the controller does not know about stays outside its loop; ``u_{-1} = u0``. A controller
    with a true ``measures_outputs`` attribute (such as :class:`recede.OffsetFreeMPC`) gets
    ``y_t`` instead of ``x_t`` (and its ``nx`` is not checked against the plant's).

    Parameters
    ----------
    plant : LinearSystem or NonlinearSystem
        The simulated plant (a discrete-time python-control model is read as a LinearSystem; otherwise
        anything with ``step(x, u, w=, v=)``, ``output(x, v=)``, ``nx``, ``nu``,
        ``ny``, ``dt``); it may differ from the controller's model but must have the same
        number of states, inputs and outputs.
    controller : controller
        Anything with ``solve(x, *, r, u_prev, v)`` returning a :class:`recede.Solution`, such
        as :class:`recede.LinearMPC`.
    x0 : array_like, shape (nx,)
        Initial plant state.
    steps : int
        Number of steps T >= 1.
    r : array_like or callable, optional
        Output reference: a vector (ny,) held, a table (rows, ny) over samples (its last row
        held past its end; for ny = 1 a 1-D sequence of length != 1 is read as a table), or a
        function of the time in seconds returning (ny,). None means zero.
    v : array_like or callable, optional
        Measured disturbance (nv,), in the same forms as ``r``. None means zero.
    w : array_like or callable, optional
        Additive process disturbance: an array (steps, nx) or a function ``(t_index, x) ->
        (nx,)``. None means zero.
    u0 : array_like, shape (nu,), optional
        The input before the first step (``u_prev`` at step 0); zeros by default.
    preview : bool, default False
        If True the controller sees the future: reference rows t+1..t+N (N the controller's
        ``horizon``) and disturbance rows t..t+N. Otherwise it gets r(t) and v(t), held.
    actuator_limits : (lo, hi) or scalar, optional
        Saturation between controller and plant (a scalar c means (-c, c)). Both commanded and
        applied inputs are recorded.
    noise : array_like or callable, optional
        Measurement noise added to what the controller sees (``y_t`` for a controller that
        measures outputs, ``x_t`` otherwise): an array (steps + 1, ny) (or (steps + 1, nx); at
        least ``steps`` rows) or a function ``(t_index, seen) -> (ny,)``. The recorded ``x`` and
        ``y`` stay the true plant signals. None means no noise.

    Returns
    -------
    SimulationResult
        The trajectory, per-step statuses and timings, and the controller's bounds and weights.

    Raises
    ------
    InfeasibleError
        If the controller's problem is infeasible at some step (the message names the step).
    SolverError
        If the solver fails at some step, or the plant state becomes non-finite.
    DimensionError
        If an array does not fit the plant, or the controller's dimensions differ from it.
    InvalidParameterError
        If ``steps`` is not an int >= 1 or another argument is malformed.
    """
    if is_control_model(plant):
        plant = as_linear_system(plant, "plant", _OWNER)
    for attribute in ("step", "output", "nx", "nu", "ny", "dt"):
        if not hasattr(plant, attribute):
            raise InvalidParameterError(
                f"plant of {_OWNER} must be a LinearSystem or NonlinearSystem (with step, output, nx, nu, ny, dt); "
                f"got {describe(plant)} without {attribute!r}."
            )
    if not callable(getattr(controller, "solve", None)):
        raise InvalidParameterError(
            f"controller of {_OWNER} must have a solve(x, *, r, u_prev, v) method; "
            f"got {describe(controller)}."
        )
    steps = as_int(steps, "steps", owner=_OWNER, minimum=1)
    if not isinstance(preview, (bool, np.bool_)):
        raise InvalidParameterError(
            f"The 'preview' parameter of {_OWNER} must be a bool. Got {describe(preview)} instead."
        )
    nx, nu, ny, dt = plant.nx, plant.nu, plant.ny, float(plant.dt)
    nv = int(getattr(plant, "nv", 0))
    measures_outputs = bool(getattr(controller, "measures_outputs", False))
    if not measures_outputs:
        _dimension(controller, "nx", nx, "simulate feeds the plant state to the controller")
    _dimension(controller, "nu", nu, "the controller must drive every plant input")
    _dimension(controller, "ny", ny, "references are given per plant output")
    controller_nv = getattr(controller, "nv", nv)
    if isinstance(controller_nv, (int, np.integer)) and controller_nv not in (0, nv):
        raise DimensionError(
            f"The controller has nv={controller_nv} measured disturbances but the plant has nv={nv}."
        )
    if nv == 0 and v is not None:
        raise DimensionError(f"v of {_OWNER} was given but the plant has no measured disturbance (nv=0).")
    horizon = int(getattr(controller, "horizon", 1))
    if preview and not hasattr(controller, "horizon"):
        raise InvalidParameterError(
            f"preview=True in {_OWNER} needs a controller with a 'horizon' attribute; "
            f"got {describe(controller)}."
        )
    rows = steps + 1 + (horizon if preview else 0)
    r_table = _signal_table(r, "r", ny, rows, dt)
    v_table = _signal_table(v, "v", nv, rows, dt)
    disturbance = _disturbance(w, steps, nx)
    measurement_noise = _noise(noise, steps, ny if measures_outputs else nx, "y" if measures_outputs else "x")
    limits = None if actuator_limits is None else as_bounds(
        actuator_limits, "actuator_limits", owner=_OWNER, size=nu, label="nu")
    u_prev = np.zeros(nu) if u0 is None else as_vector(u0, "u0", owner=_OWNER, size=nu, label="nu")
    first_input = u_prev.copy()

    x = np.empty((steps + 1, nx))
    y = np.empty((steps + 1, ny))
    u_applied = np.empty((steps, nu))
    u_commanded = np.empty((steps, nu))
    solve_time, cost, slack = np.zeros(steps), np.zeros(steps), np.zeros(steps)
    iterations = np.zeros(steps, dtype=np.int64)
    statuses: list[Status] = []
    x[0] = as_vector(x0, "x0", owner=_OWNER, size=nx, label="nx")
    uses_v = v is not None and bool(controller_nv)

    def observe(t: int, x_t: FloatArray) -> FloatArray:
        y[t] = plant.output(x_t, v=v_table[t] if nv else None)
        seen = y[t] if measures_outputs else x_t
        if measurement_noise is not None:
            seen = seen + measurement_noise(t, seen)
        return seen

    def decide(t: int, x_t: FloatArray, seen: FloatArray, u_prev: FloatArray) -> FloatArray:
        ref = None if r is None else (r_table[t + 1 : t + 1 + horizon] if preview else r_table[t])
        meas = (v_table[t : t + horizon + 1] if preview else v_table[t]) if uses_v else None
        solution = controller.solve(seen, r=ref, u_prev=u_prev, v=meas)
        _check_solution(solution, t, dt)
        move = np.asarray(solution.u, dtype=np.float64).reshape(nu)
        u_commanded[t] = move
        statuses.append(solution.status)
        solve_time[t] = float(getattr(solution, "solve_time", 0.0))
        iterations[t] = int(getattr(solution, "iterations", 0))
        cost[t] = float(getattr(solution, "cost", np.nan))
        slack[t] = float(getattr(solution, "slack", 0.0))
        return move

    def advance(t: int, x_t: FloatArray, move: FloatArray) -> FloatArray:
        u_applied[t] = move if limits is None else np.clip(move, limits[0], limits[1])
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is reported just below
            x[t + 1] = plant.step(x_t, u_applied[t], w=disturbance(t, x_t), v=v_table[t] if nv else None)
        if not np.all(np.isfinite(x[t + 1])):
            raise SolverError(
                f"simulate: the plant state became non-finite at step {t + 1} "
                f"(t = {(t + 1) * dt:g} s); the closed loop diverged."
            )
        return x[t + 1]

    closed_loop(steps, x[0], u_prev, observe, decide, advance)
    y[steps] = plant.output(x[steps], v=v_table[steps] if nv else None)

    names = {key: tuple(value) for key, value in getattr(plant, "names", {}).items()}
    for key, size in (("x", nx), ("u", nu), ("y", ny), ("v", nv)):
        if len(names.get(key, ())) != size:
            names[key] = tuple(f"{key}{i + 1}" for i in range(size))
    iterations.flags.writeable = False
    cost_kind, weights = controller_cost(controller, nu)
    return SimulationResult(
        t=_frozen(np.arange(steps + 1, dtype=np.float64) * dt),
        x=_frozen(x),
        u=_frozen(u_applied),
        u_commanded=_frozen(u_commanded),
        y=_frozen(y),
        r=_frozen(r_table[: steps + 1].copy()),
        v=_frozen(v_table[: steps + 1].copy()),
        status=tuple(statuses),
        solve_time=_frozen(solve_time),
        iterations=iterations,
        cost=_frozen(cost),
        slack=_frozen(slack),
        bounds=controller_bounds(controller, {"u": nu, "du": nu, "y": ny, "x": nx}),
        names=names,
        weights=weights,
        cost_kind=cost_kind,
        u0=_frozen(first_input),
        actuator_limits=None if limits is None else (_frozen(limits[0]), _frozen(limits[1])),
        dt=dt,
    )
