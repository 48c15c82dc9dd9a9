"""The suite's tolerance constants (tests/support/tolerances.py) still name the defaults of their routes."""

import inspect

import daqp
import highspy

import recede as rc
from recede.codegen._generate import _TOLERANCES
from recede.mpc.explicit._mpqp import solve_mpqp
from recede.qp import OSQP_DEFAULTS
from support import tolerances as tol


def test_constants_equal_the_solver_defaults() -> None:
    assert daqp.Model().settings["primal_tol"] == tol.DAQP_PRIMAL_TOL
    assert OSQP_DEFAULTS["eps_abs"] == OSQP_DEFAULTS["eps_rel"] == tol.OSQP_EPS and OSQP_DEFAULTS["polishing"]
    highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)
    assert highs.getOptionValue("primal_feasibility_tolerance")[1] == tol.HIGHS_FEAS_TOL
    assert highs.getOptionValue("dual_feasibility_tolerance")[1] == tol.HIGHS_FEAS_TOL
    assert _TOLERANCES["double"][0] == tol.CODEGEN_PRIMAL_TOL
    from recede.sets import _tolerance
    assert _tolerance.TOL == tol.SET_CHECK_TOL and _tolerance.GEOMETRY_TOL == tol.SET_TOL
    for method in (rc.Polytope.contains, rc.Polytope.is_subset):  # None: the relative TOL of recede.sets
        assert inspect.signature(method).parameters["tol"].default is None, method
    assert inspect.signature(rc.Polytope.minimal).parameters["tol"].default == tol.SET_TOL
    assert inspect.signature(solve_mpqp).parameters["tol"].default == tol.MPQP_TOL
    assert inspect.signature(rc.NonlinearMPC).parameters["tol"].default == tol.SQP_TOL
    assert tol.SAFETY >= 1.0
