"""HiGHS's model statuses, read as recede's Status (one table for the LP and MILP routes).

The meanings are those of HiGHS's ``HighsModelStatus`` (``lp_data/HConst.h``). ``kOptimal`` holds to
HiGHS's feasibility and optimality tolerances (and, for a MILP, its relative gap ``mip_rel_gap``).
``kUnboundedOrInfeasible`` is resolved by the caller, which knows how to test feasibility.
"""

from __future__ import annotations

import highspy

from ._status import Status

__all__ = ["highs_outcome"]

_MS = highspy.HighsModelStatus
_TABLE: dict[object, tuple[Status, str]] = {
    _MS.kOptimal: (Status.OPTIMAL, "optimal"),
    _MS.kInfeasible: (Status.INFEASIBLE, "infeasible"),
    _MS.kUnbounded: (Status.UNBOUNDED, "unbounded"),
    _MS.kUnboundedOrInfeasible: (Status.NUMERICAL_ERROR, "unbounded or infeasible"),
    _MS.kTimeLimit: (Status.ITERATION_LIMIT, "time limit reached"),
    _MS.kIterationLimit: (Status.ITERATION_LIMIT, "iteration limit reached"),
    _MS.kSolutionLimit: (Status.ITERATION_LIMIT, "MIP solution limit reached"),
    _MS.kObjectiveBound: (Status.NUMERICAL_ERROR, "stopped at an objective bound (recede sets none)"),
    _MS.kObjectiveTarget: (Status.NUMERICAL_ERROR, "stopped at an objective target (recede sets none)"),
    _MS.kInterrupt: (Status.NUMERICAL_ERROR, "interrupted"),
    _MS.kMemoryLimit: (Status.NUMERICAL_ERROR, "memory limit reached"),
    _MS.kModelEmpty: (Status.NUMERICAL_ERROR, "empty model"),
    _MS.kUnknown: (Status.NUMERICAL_ERROR, "status unknown (solve ended without a verdict)"),
    _MS.kNotset: (Status.NUMERICAL_ERROR, "no status set"),
    _MS.kLoadError: (Status.NUMERICAL_ERROR, "load error"),
    _MS.kModelError: (Status.NUMERICAL_ERROR, "model error"),
    _MS.kPresolveError: (Status.NUMERICAL_ERROR, "presolve error"),
    _MS.kSolveError: (Status.NUMERICAL_ERROR, "solve error"),
    _MS.kPostsolveError: (Status.NUMERICAL_ERROR, "postsolve error"),
}
if hasattr(_MS, "kHighsInterrupt"):
    _TABLE[_MS.kHighsInterrupt] = (Status.NUMERICAL_ERROR, "interrupted")


def highs_outcome(model_status: object) -> tuple[Status, str]:
    """``(Status, message)`` for a ``HighsModelStatus``; a status HiGHS added later is NUMERICAL_ERROR."""
    status, meaning = _TABLE.get(model_status, (Status.NUMERICAL_ERROR, "a model status recede does not know"))
    return status, f"HiGHS: {meaning} ({model_status})"
