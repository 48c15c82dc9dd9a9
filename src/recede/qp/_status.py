"""The one status type every solver adapter and controller reports."""

from __future__ import annotations

import enum

__all__ = ["Status"]


class Status(enum.Enum):
    """Outcome of a solve.

    OPTIMAL          solved to the tolerance asked for (the solver's own, or the controller's ``tol``)
    INACCURATE       the solver stopped at a point that misses that tolerance (it stalled, or reports an
                     inexact optimum or an unproven integer optimum); the point is returned, finite but
                     uncertified, and ``ctrl(x)`` treats it as a failure
    FALLBACK         the solve failed and the controller's fallback move was applied (see ``cause``)
    INFEASIBLE       the problem has no feasible point
    UNBOUNDED        the objective is unbounded below
    ITERATION_LIMIT  the solver hit its iteration or time limit
    NUMERICAL_ERROR  the solver stopped for numerical reasons (cycling, singular or nonconvex data) or
                     returned a flag its documentation does not define
    """

    OPTIMAL = "optimal"
    INACCURATE = "inaccurate"
    FALLBACK = "fallback"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    ITERATION_LIMIT = "iteration_limit"
    NUMERICAL_ERROR = "numerical_error"

    @property
    def usable(self) -> bool:
        """True when the accompanying move may be applied (OPTIMAL or FALLBACK)."""
        return self in (Status.OPTIMAL, Status.FALLBACK)
