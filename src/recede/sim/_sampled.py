"""Continuous-time adaptive controllers run as sampled-data controllers in ``simulate``/``monte_carlo``."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._controller import Controller, Memory, Step
from .._validate import as_float, as_int, as_vector, describe
from ..errors import DimensionError, InvalidParameterError
from ..qp import Status

FloatArray = NDArray[np.float64]

__all__ = ["SampledController"]

_OWNER = "SampledController"


class SampledController(Controller):
    """A continuous-time controller ODE sampled every ``dt`` seconds, with the measurement held.

    ``design`` is a controller written as an ODE driven by the measured plant state ``x`` and the
    command ``r`` (:class:`recede.control.MRAC`, :class:`~recede.control.StateFeedbackMRAC`,
    :class:`~recede.control.L1AdaptiveController`): it provides ``initial_state(x0)``,
    ``law(z, x, r) -> u`` and ``rate(z, x, r) -> dz/dt``. At each sample ``solve(x, r=...)`` returns
    ``u = law(z, x, r)`` and then integrates ``z`` over one sample with ``x`` and ``r`` held
    (``substeps`` classical RK4 steps), so the plant, discretised by zero-order hold at ``dt``
    (``LinearSystem.from_continuous``), sees ``u`` held over the sample. As ``dt`` shrinks the loop
    approaches the continuous one that the design's own ``simulate`` integrates.

    The controller state starts from ``design.initial_state(x)`` at the first ``solve`` of a loop
    (``theta0`` sets the initial estimate); ``monte_carlo`` restores that for every run. A ``Solution``
    carries ``u`` and a zero-length plan (``horizon`` is 0); its cost is 0 and its status OPTIMAL, since
    nothing is optimised.

    Parameters
    ----------
    design : MRAC, StateFeedbackMRAC or L1AdaptiveController
        The continuous-time controller.
    dt : float
        Sample time (s) > 0; it must equal the simulated plant's ``dt``.
    substeps : int, default 4
        RK4 steps per sample for the controller's own state.
    theta0 : array_like, optional
        Initial parameter estimate (zeros).
    """

    __slots__ = ("design", "substeps", "theta0", "_dt", "_nx")
    design: Any
    substeps: int
    theta0: FloatArray | None
    _dt: float
    _nx: int
    _memory: _Memory

    def __init__(self, design: Any, dt: float, *, substeps: int = 4, theta0: Any = None) -> None:
        for method in ("initial_state", "law", "rate"):
            if not callable(getattr(design, method, None)):
                raise InvalidParameterError(
                    f"design of {_OWNER} must be a continuous-time controller with initial_state, law and rate "
                    f"(MRAC, StateFeedbackMRAC, L1AdaptiveController); got {describe(design)} without {method!r}.")
        dt_ = as_float(dt, "dt", owner=_OWNER, minimum=0.0, strict=True)
        substeps_ = as_int(substeps, "substeps", owner=_OWNER, minimum=1)
        nx = int(design.nx)
        theta = None if theta0 is None else np.array(theta0, dtype=np.float64)
        design.initial_state(np.zeros(nx), theta)  # validates theta0 now
        self._set(design=design, _dt=dt_, substeps=substeps_, _nx=nx, theta0=theta)

    def _new_memory(self) -> _Memory:
        return _Memory()

    dt = property(lambda self: self._dt, doc="Sample time in seconds.")
    nx = property(lambda self: self._nx, doc="Length of the state ``solve`` expects (the design's nx).")
    nu = property(lambda self: 1, doc="Number of inputs: one.")
    ny = property(lambda self: 1, doc="Number of outputs: one (the command tracks it).")
    nv = property(lambda self: 0, doc="Measured disturbances: none.")
    horizon = property(lambda self: 0, doc="No plan: 0.")

    @property
    def state(self) -> FloatArray | None:
        """The controller's current ODE state (None before the first solve)."""
        z = self._memory.z
        return None if z is None else z.copy()

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        """The move at the sampled state ``x`` (``u_prev`` and ``v`` are ignored); then the controller state
        advances by one sample with ``x`` and ``r`` held."""
        start = time.perf_counter()
        xv = as_vector(x, "x", owner=f"{_OWNER}.solve", size=self.nx, label="nx")
        command = _command(r)
        z = self._memory.z
        if z is None:
            z = np.asarray(self.design.initial_state(xv, self.theta0), dtype=np.float64)
        u = self.design.law(z, xv, command)
        h = self.dt / self.substeps
        rate = self.design.rate
        for _ in range(self.substeps):
            k1 = rate(z, xv, command)
            k2 = rate(z + 0.5 * h * k1, xv, command)
            k3 = rate(z + 0.5 * h * k2, xv, command)
            k4 = rate(z + h * k3, xv, command)
            z = z + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if not (np.all(np.isfinite(z)) and np.isfinite(u)):
            raise InvalidParameterError(
                f"{_OWNER}: the controller state became non-finite (dt={self.dt:g} s may be too long for "
                f"the adaptation rate); use a shorter dt or more substeps.")
        self._memory.z = z
        move = np.array([u])
        return Step(Status.OPTIMAL, move, np.empty((0, 1)), None, None, "sampled continuous-time controller", 0,
                    time.perf_counter() - start, 0.0, (), 0.0, lambda key: xv.reshape(1, -1).copy())

    def _summary(self) -> str:
        return f"{self.design!r}, dt={self.dt:g}, substeps={self.substeps}"


class _Memory(Memory):
    """The per-loop controller state (None until the first solve of a loop), besides the base's plan."""

    __slots__ = ("z",)

    def reset(self) -> None:
        self.z: FloatArray | None = None
        super().reset()


def _command(r: Any) -> float:
    if r is None:
        return 0.0
    arr = np.asarray(r, dtype=np.float64)
    if arr.ndim == 2 and arr.shape[1] == 1:  # a preview table: the current row
        arr = arr[0]
    if arr.size != 1:
        raise DimensionError(
            f"r of {_OWNER}.solve must be a scalar command (shape (1,)); got shape {arr.shape}. Give the plant "
            f"a single output (C = c') so that simulate passes one reference.")
    value = float(arr.reshape(-1)[0])
    if not np.isfinite(value):
        raise InvalidParameterError(f"r of {_OWNER}.solve must be finite; got {value}.")
    return value
