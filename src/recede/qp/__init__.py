"""Quadratic programs and the solvers behind every controller.

ParametricQP   QP data affine in a parameter vector theta (built once, solved many times)
QPResult       what a backend returns for one solve
QPBounds       the constant bound vectors of one solve (per-call bounds without a new setup)
Status         the one status enum (OPTIMAL, FALLBACK, INFEASIBLE, ...)
DaqpBackend    dense dual active-set (DAQP), the default
OsqpBackend    sparse ADMM (OSQP), polished
make_backend   set up a backend by name ("daqp" or "osqp")
OnlineBackend  the protocol of a backend with per-solve bounds (QPBounds) and a changeable cost (set_cost)
solve_lp       one LP through HiGHS (min c'x s.t. A_ub x <= b_ub, A_eq x = b_eq, bounds)
LinearProgram  an LP with fixed constraints solved for many costs (warm-started HiGHS)
LPResult       what an LP solve returns (x, value, status)
MIQP           a mixed-integer QP/LP with binary variables; MIQPSolver (DAQP's or our branch-and-bound,
               HiGHS for MILPs), solve_miqp, MIQPResult
daqp_outcome, osqp_outcome, highs_outcome
               a solver's own flag read as (Status, message), from one table per solver
               (DAQP_FLAGS, OSQP_FLAGS); OSQP_DEFAULTS, the OSQP settings the backends use
quiet_stdout   a context that discards what is printed on sys.stdout (OSQP prints there)
shared_program a LinearProgram on the thread's shared HiGHS object, for batches of LPs (recede.sets)
"""

from ._lp import LinearProgram, LPResult, shared_program, solve_lp
from ._miqp import MIQP, MIQPResult, MIQPSolver, solve_miqp
from ._backends import BACKENDS, DaqpBackend, OnlineBackend, OsqpBackend, QPBackend, make_backend
from ._daqp import DAQP_FLAGS, DAQP_INF, daqp_outcome
from ._highs import highs_outcome
from ._osqp import OSQP_DEFAULTS, OSQP_FLAGS, osqp_outcome, quiet_stdout
from ._parametric import ParametricQP, QPBounds, QPResult
from ._status import Status

__all__ = [
    "ParametricQP", "QPResult", "QPBounds", "Status", "QPBackend", "OnlineBackend", "DaqpBackend", "OsqpBackend",
    "make_backend", "BACKENDS", "solve_lp", "LinearProgram", "LPResult",
    "MIQP", "MIQPResult", "MIQPSolver", "solve_miqp",
    "DAQP_FLAGS", "DAQP_INF", "daqp_outcome", "OSQP_FLAGS", "OSQP_DEFAULTS", "osqp_outcome", "highs_outcome",
    "quiet_stdout", "shared_program",
]
