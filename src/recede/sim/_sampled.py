"""Continuous-time adaptive controllers run as sampled-data controllers in ``simulate``/``monte_carlo``."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import as_float, as_int, as_vector, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError
from ..mpc import Solution
from ..qp import Status

FloatArray = NDArray[np.float64]

__all__ = ["SampledController"]

_OWNER = "SampledController"


class SampledController:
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

    _loop_state = ("_memory",)
    horizon = 0
    nu = 1
    ny = 1

    @checked_keywords
    def __init__(self, design: Any, dt: float, *, substeps: int = 4, theta0: Any = None) -> None:
        for method in ("initial_state", "law", "rate"):
            if not callable(getattr(design, method, None)):
                raise InvalidParameterError(
                    f"design of {_OWNER} must be a continuous-time controller with initial_state, law and rate "
                    f"(MRAC, StateFeedbackMRAC, L1AdaptiveController); got {describe(design)} without {method!r}.")
        self.design = design
        self.dt = as_float(dt, "dt", owner=_OWNER, minimum=0.0, strict=True)
        self.substeps = as_int(substeps, "substeps", owner=_OWNER, minimum=1)
        self.nx = int(design.nx)
        self.theta0 = None if theta0 is None else np.array(theta0, dtype=np.float64)
        design.initial_state(np.zeros(self.nx), self.theta0)  # validates theta0 now
        self._args: dict[str, Any] = {"design": design, "dt": self.dt, "substeps": self.substeps,
                                      "theta0": self.theta0}
        self._memory = _Memory()

    def replace(self, **changes: Any) -> SampledController:
        """A new controller with some arguments changed (and a fresh controller state)."""
        unknown = set(changes) - set(self._args)
        if unknown:
            raise InvalidParameterError(
                f"{_OWNER}.replace got unknown arguments {sorted(unknown)}; expected some of {sorted(self._args)}.")
        args = {**self._args, **changes}
        return SampledController(args.pop("design"), args.pop("dt"), **args)

    def __reduce__(self) -> tuple[Any, ...]:
        return _rebuild, (self._args,)

    @property
    def state(self) -> FloatArray | None:
        """The controller's current ODE state (None before the first solve)."""
        z = self._memory.z
        return None if z is None else z.copy()

    def solve(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None) -> Solution:
        """The move at the sampled state ``x``; then the controller state advances by one sample.

        Parameters
        ----------
        x : array_like, shape (nx,)
            The measured plant state (held over the sample).
        r : float or array_like, optional
            The command: a scalar, shape (1,), or a preview table (rows, 1) of which row 0 is used;
            None means 0.
        u_prev, v : optional
            Accepted for the controller protocol and ignored.
        """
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
        return Solution(u=move, U=np.empty((0, 1)), cost=0.0, status=Status.OPTIMAL, iterations=0,
                        solve_time=time.perf_counter() - start, active_set=(), slack=0.0,
                        message="sampled continuous-time controller", cause=None,
                        _predict=lambda key: xv.reshape(1, -1).copy())

    def __call__(self, x: Any, *, r: Any = None, u_prev: Any = None, v: Any = None) -> FloatArray:
        """``solve(x, r=r).u``."""
        return self.solve(x, r=r, u_prev=u_prev, v=v).u

    def __repr__(self) -> str:
        return f"SampledController({self.design!r}, dt={self.dt:g}, substeps={self.substeps})"


class _Memory:
    """The per-loop controller state (None until the first solve of a loop)."""

    __slots__ = ("z",)

    def __init__(self) -> None:
        self.z: FloatArray | None = None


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


def _rebuild(args: dict[str, Any]) -> SampledController:
    rest = dict(args)
    return SampledController(rest.pop("design"), rest.pop("dt"), **rest)
