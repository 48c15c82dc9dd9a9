"""The frozen result of one controller solve."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InfeasibleError, SolverError
from ..qp import Status

FloatArray = NDArray[np.float64]

__all__ = ["Solution"]


@dataclass(frozen=True, eq=False)
class Solution:
    """Result of ``controller.solve(x, ...)``.

    Attributes
    ----------
    u : ndarray (nu,)
        The move to apply now. For INACCURATE, the solver's last point (finite, not certified; ``ctrl(x)``
        treats it as a failure); NaN-filled for the other failures.
    U : ndarray (N, nu)
        Planned inputs u_0..u_{N-1} (held after the control horizon).
    X : ndarray (N+1, nx)
        Predicted states x_0..x_N of the controller's model (x_0 is x, or x(t+d) with input delay d).
    Y : ndarray (N+1, ny)
        Predicted outputs y_0..y_N.
    cost : float
        DESIGN.md's objective at the plan (NaN unless ``usable`` or INACCURATE).
    status : Status
        OPTIMAL (the requested tolerance is met), INACCURATE, FALLBACK (``cause`` says why) or the failure.
    iterations : int
        Solver iterations.
    solve_time : float
        Wall time of the QP solve in seconds.
    active_set : tuple of int
        Active constraints: ``i < n_variables`` is a simple bound of z_i, larger indices are QP rows.
    slack : float
        The soft-constraint slack eps (0.0 without soft constraints).
    message : str
        The solver's own word on the outcome.
    cause : Status or None
        For FALLBACK, the status of the failed solve.
    """

    # __slots__ written out: dataclass(slots=True) breaks frozen __setattr__ on Python 3.11
    __slots__ = ("u", "U", "cost", "status", "iterations", "solve_time", "active_set", "slack", "message",
                 "cause", "_predict")
    u: FloatArray
    U: FloatArray
    cost: float
    status: Status
    iterations: int
    solve_time: float
    active_set: tuple[int, ...]
    slack: float
    message: str
    cause: Status | None
    _predict: Any

    @property
    def X(self) -> FloatArray:
        """Predicted states x_0..x_N, shape (N+1, nx)."""
        return self._predict("X")

    @property
    def Y(self) -> FloatArray:
        """Predicted outputs y_0..y_N, shape (N+1, ny)."""
        return self._predict("Y")

    @property
    def ok(self) -> bool:
        """True when the solve reached OPTIMAL."""
        return self.status is Status.OPTIMAL

    @property
    def usable(self) -> bool:
        """True when ``u`` is a valid move (OPTIMAL or FALLBACK)."""
        return self.status is Status.OPTIMAL or self.status is Status.FALLBACK

    def raise_for_status(self) -> Solution:
        """Return self if OPTIMAL; raise InfeasibleError or SolverError otherwise."""
        if self.status is Status.OPTIMAL:
            return self
        reason = self.cause if self.status is Status.FALLBACK else self.status
        text = f"solve ended with status {self.status.name}"
        if self.status is Status.FALLBACK and reason is not None:
            text += f" (after {reason.name})"
        text += f": {self.message}"
        if reason is Status.INFEASIBLE:
            raise InfeasibleError(
                text + ". The state may lie outside the feasible set; soften output or state "
                "constraints (Constraints(soft={'y': rho})) or use on_failure='fallback'."
            )
        raise SolverError(text + ".")

    def __repr__(self) -> str:
        return (f"Solution(status={self.status.name}, u={np.array2string(self.u, precision=4)}, "
                f"cost={self.cost:.6g}, iterations={self.iterations}, solve_time={self.solve_time:.2e} s)")
