"""What the suite asserts against: the tolerance each solver route was asked for, times a stated safety factor.

A test that compares a number produced by a solver (with another route, a closed form or a bound) allows the
error that solver was allowed, never the last bits one CPU gave.  Write such a tolerance from these names,
for example ``atol=SAFETY * DAQP_PRIMAL_TOL * max(1, |reference|)``; ``tests/test_tolerances.py`` checks that
each constant still equals the default of the route it names, so a changed default shows up there first.
Exact equality stays right for integers, for a copy, and for one deterministic call repeated on one machine.
"""

from typing import Any

#: Safety factor on a solver's tolerance when its result is compared with another route: a solution within
#: tolerance ``t`` on the constraints can be off by a few ``t`` (times the problem's conditioning) in ``z``.
SAFETY = 10.0

#: DAQP's default ``primal_tol`` (feasibility of the constraints it treats as satisfied), used by LinearMPC and
#: every condensed controller unless ``solver_options`` sets it.
DAQP_PRIMAL_TOL = 1e-6

#: OSQP as recede sets it up (``recede.qp._backends.OSQP_DEFAULTS``): ``eps_abs = eps_rel``, then polished.
OSQP_EPS = 1e-8

#: HiGHS' default primal and dual feasibility tolerance (the LPs of LPMPC and of the set computations).
HIGHS_FEAS_TOL = 1e-7

#: The generated C's QP solver in double precision (``recede.codegen._generate._TOLERANCES["double"]``).
CODEGEN_PRIMAL_TOL = 1e-10

#: The default relative ``tol`` of the set checks (``contains``, ``is_subset``: ``tol=None``), ``recede.sets._tolerance.TOL``.
SET_CHECK_TOL = 1e-7

#: The default ``tol`` of ``Polytope.minimal`` (redundancy removal), the geometry tolerance of the enumerations.
SET_TOL = 1e-9

#: ``solve_mpqp``'s default ``tol`` (the facets of an explicit law's critical regions).
MPQP_TOL = 1e-8

#: SQP's default stopping tolerance on the KKT residual (``NonlinearMPC(tol=...)``).
SQP_TOL = 1e-6

#: What :func:`tight` asks DAQP for: the feasibility of the generated C's QP solver and of the mpQP's DAQP.
TIGHT_PRIMAL_TOL = CODEGEN_PRIMAL_TOL

#: Two routes that were both asked for :data:`TIGHT_PRIMAL_TOL` (the generated C against :func:`tight`, an
#: explicit law against :func:`tight`): 100x that for the conditioning of the condensed QPs (AFTI-16's
#: condensed Hessian has condition ~3.6e4).
TIGHT_AGREEMENT = 100 * TIGHT_PRIMAL_TOL


def tight(ctrl: Any) -> Any:
    """``ctrl`` again (fresh solver state) with its DAQP asked for :data:`TIGHT_PRIMAL_TOL`.

    At DAQP's default (1e-6) a move can be off by about that much; a reference for a route asked for 1e-10
    (the generated C, an explicit law) must be asked for as much to be compared to :data:`TIGHT_AGREEMENT`.
    """
    return ctrl.replace(solver_options={"primal_tol": TIGHT_PRIMAL_TOL})
