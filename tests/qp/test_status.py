"""Status and the solver tables: every solver flag maps to what its own header or docs say it means."""

import highspy
import numpy as np
import pytest

from recede.qp import (DAQP_FLAGS, OSQP_FLAGS, MIQPSolver, ParametricQP, Status, daqp_outcome, highs_outcome,
                       make_backend, osqp_outcome)


def test_usable_only_for_optimal_and_fallback():
    assert {s for s in Status if s.usable} == {Status.OPTIMAL, Status.FALLBACK}
    assert Status("infeasible") is Status.INFEASIBLE
    assert Status("inaccurate") is Status.INACCURATE and not Status.INACCURATE.usable


def test_daqp_flags_follow_its_header():
    # DAQP 0.11 csrc/include/constants.h: only EXIT_OPTIMAL (1) is a solve to its tolerances
    assert daqp_outcome(1)[0] is Status.OPTIMAL
    for flag in (2, 3, 4, 5):  # soft-optimal, constrained point, optimal inexact, feasible
        assert daqp_outcome(flag)[0] is Status.INACCURATE, flag
    expected = {-1: Status.INFEASIBLE, -2: Status.NUMERICAL_ERROR, -3: Status.UNBOUNDED, -4: Status.ITERATION_LIMIT,
                -5: Status.NUMERICAL_ERROR, -6: Status.NUMERICAL_ERROR, -7: Status.ITERATION_LIMIT,
                -8: Status.NUMERICAL_ERROR}
    for flag, status in expected.items():
        assert daqp_outcome(flag)[0] is status, flag
    assert set(DAQP_FLAGS) == {1, 2, 3, 4, 5, *expected}
    status, message = daqp_outcome(9)
    assert status is Status.NUMERICAL_ERROR and "not an exit flag" in message and "9" in message


def test_osqp_flags_follow_its_constants():
    from osqp.interface import SolverStatus
    names = {int(m.value): m.name for m in SolverStatus}
    assert set(OSQP_FLAGS) == set(names)  # every status OSQP defines has an entry
    assert osqp_outcome(1)[0] is Status.OPTIMAL
    assert osqp_outcome(2)[0] is Status.INACCURATE
    assert names[4] == "OSQP_PRIMAL_INFEASIBLE_INACCURATE" and osqp_outcome(4)[0] is Status.NUMERICAL_ERROR
    assert osqp_outcome(3)[0] is Status.INFEASIBLE and osqp_outcome(5)[0] is Status.UNBOUNDED
    assert osqp_outcome(7)[0] is Status.ITERATION_LIMIT
    assert osqp_outcome(99)[0] is Status.NUMERICAL_ERROR


def test_every_highs_model_status_has_a_meaning():
    for name, value in highspy.HighsModelStatus.__members__.items():
        status, message = highs_outcome(value)
        assert "does not know" not in message, name
        assert (status is Status.OPTIMAL) == (name == "kOptimal"), name
    assert highs_outcome(highspy.HighsModelStatus.kInterrupt)[0] is Status.NUMERICAL_ERROR


def _box_qp(H, lb, ub):
    n = H.shape[0]
    return ParametricQP(H, np.eye(n), np.zeros(n), np.zeros((0, n)), np.zeros(0), np.zeros((0, n)), np.zeros(0),
                        np.zeros((0, n)), lb, ub, np.zeros(0, dtype=bool), np.zeros((n, n)), np.zeros(n), 0.0)


def test_daqp_infeasible_on_box_bounds_is_a_numerical_error():
    """A QP with only box bounds cannot be infeasible: a DAQP infeasibility verdict there (seen with a linear
    term of 4e19, the PID example's plant grown large) is reported as a numerical error, not INFEASIBLE."""
    from recede.examples import pid_matching
    mpc = pid_matching().mpc
    backend = make_backend(mpc.qp, "daqp")
    theta = mpc.parameters(4.7e10 * np.array([1.0, 0.5, 1.0, 0.0]))
    res = backend.solve(theta)
    assert res.status is not Status.INFEASIBLE
    if res.status is not Status.OPTIMAL:
        assert res.status is Status.NUMERICAL_ERROR and "an LP finds a point" in res.message


def test_daqp_infeasible_is_confirmed_by_an_lp():
    # 0 <= z <= 1 with the row z >= 2 (a parameter shifts it): truly infeasible
    qp = ParametricQP(np.eye(1), np.zeros((1, 1)), np.zeros(1), np.ones((1, 1)), np.full(1, 2.0), np.ones((1, 1)),
                      np.full(1, np.inf), np.zeros((1, 1)), np.zeros(1), np.ones(1), np.zeros(1, dtype=bool),
                      np.zeros((1, 1)), np.zeros(1), 0.0)
    backend = make_backend(qp, "daqp")
    res = backend.solve(np.zeros(1))
    assert res.status is Status.INFEASIBLE and "confirmed by an LP" in res.message and np.isnan(res.z).all()
    assert backend.solve(np.array([-1.5])).status is Status.OPTIMAL  # the row moved within reach


def test_osqp_prints_nothing_on_stdout(capfd):
    # nothing active at the optimum: OSQP's polishing would print "Polishing not needed ..." on C stdout
    qp = _box_qp(np.eye(2), -10 * np.ones(2), 10 * np.ones(2))
    res = make_backend(qp, "osqp").solve(np.ones(2))
    assert res.status is Status.OPTIMAL
    out, err = capfd.readouterr()
    assert out == "" and "Polishing" not in err


def test_daqp_miqp_inexact_flag_is_proved_or_reported():
    """DAQP's branch-and-bound on a singular Hessian ends with flag 4 (regularised, maybe suboptimal): such an
    answer is proved by our branch-and-bound before it is called OPTIMAL, and agrees with enumeration."""
    from qp.test_miqp import enumerate_binaries, random_problem
    rng = np.random.default_rng(11)
    inexact = 0
    for _ in range(4):
        p = random_problem(rng, rank=4)  # singular Hessian
        res = MIQPSolver(p, "daqp").solve()
        inexact += "flag 4" in res.message
        assert res.status is Status.OPTIMAL
        assert "flag 4" not in res.message or "proved optimal" in res.message
        assert res.objective == pytest.approx(enumerate_binaries(p), abs=1e-6)
    assert inexact  # the flag-4 route was exercised


def test_osqp_equality_rows_tolerate_last_bit_differences():
    """An equality row's bounds are two rows of one product: other BLAS kernels can make lower exceed upper
    by an ulp (seen with OPENBLAS_CORETYPE=Sandybridge); that is not infeasibility."""
    n = 2
    qp = ParametricQP(np.eye(n), np.zeros((1, n)), np.zeros(n), np.ones((1, n)), np.zeros(1), np.ones((1, 1)),
                      np.zeros(1), np.ones((1, 1)), -np.ones(n), np.ones(n), np.ones(1, dtype=bool), np.zeros((1, 1)),
                      np.zeros(1), 0.0)
    backend = make_backend(qp, "osqp")
    backend._c[-1] -= 5.6e-17  # upper bound of the equality row one ulp below its lower bound
    res = backend.solve(np.array([0.17520471745700023]))
    assert res.status is Status.OPTIMAL and abs(res.z.sum() - 0.17520471745700023) <= 1e-7
    backend._c[-1] -= 1e-3  # a real gap is still infeasible
    assert backend.solve(np.array([0.17520471745700023])).status is Status.INFEASIBLE
