"""MIQP / MILP solvers against enumeration of the binaries (each fixed-binary problem by Clarabel or HiGHS)."""

import itertools
import pickle

import cvxpy as cp
import numpy as np
import pytest

from recede.errors import DimensionError, InvalidParameterError
from recede.qp import MIQP, MIQPSolver, Status, solve_lp, solve_miqp

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def random_problem(rng, quadratic=True, n=7, nb=4, m=6, rank=None):
    H = None
    if quadratic:
        M = rng.standard_normal((n, rank or n))
        H = M @ M.T
    A = rng.standard_normal((m, n))
    upper = rng.uniform(0.0, 2.0, m)
    f = 3.0 * rng.standard_normal(n)
    binary = np.sort(rng.choice(n, nb, replace=False))
    return MIQP(H, f, A, None, upper, np.full(n, -5.0), np.full(n, 5.0), binary=binary)


def enumerate_binaries(p):
    """The optimum over every binary assignment, each continuous problem solved independently."""
    best = np.inf
    for combo in itertools.product([0.0, 1.0], repeat=p.n_binary):
        lb, ub = p.lb.copy(), p.ub.copy()
        lb[p.binary] = ub[p.binary] = combo
        if p.H is None:
            res = solve_lp(p.f, p.A, p.upper, bounds=(lb, ub))
            value = res.value if res.status is Status.OPTIMAL else np.inf
        else:
            z = cp.Variable(p.n_variables)
            prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(p.H)) + p.f @ z),
                              [p.A @ z <= p.upper, z >= lb, z <= ub])
            prob.solve(solver="CLARABEL", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
            value = prob.value if prob.status == "optimal" else np.inf
        best = min(best, value)
    return best


@pytest.mark.parametrize("solver", ["daqp", "bnb"])
def test_miqp_matches_enumeration(solver):
    rng = np.random.default_rng(11)
    for trial in range(4):
        p = random_problem(rng, rank=None if trial % 2 else 4)  # every other Hessian singular
        res = solve_miqp(p, solver=solver)
        assert res.status is Status.OPTIMAL
        assert res.objective == pytest.approx(enumerate_binaries(p), abs=1e-6)
        assert set(np.unique(res.z[p.binary])) <= {0.0, 1.0}
        assert np.all(p.A @ res.z <= p.upper + 1e-6)


def test_milp_matches_enumeration_and_cvxpy_highs():
    rng = np.random.default_rng(5)
    for _ in range(6):
        p = random_problem(rng, quadratic=False)
        res = solve_miqp(p)
        assert res.status is Status.OPTIMAL
        assert res.objective == pytest.approx(enumerate_binaries(p), abs=1e-7)
        # cvxpy with HiGHS as its MI solver, binaries declared as cvxpy booleans
        zc = cp.Variable(p.n_variables - p.n_binary)
        zb = cp.Variable(p.n_binary, boolean=True)
        cont = np.setdiff1d(np.arange(p.n_variables), p.binary)
        expr = p.A[:, cont] @ zc + p.A[:, p.binary] @ zb
        prob = cp.Problem(cp.Minimize(p.f[cont] @ zc + p.f[p.binary] @ zb),
                          [expr <= p.upper, zc >= -5, zc <= 5])
        prob.solve(solver="HIGHS")
        assert res.objective == pytest.approx(prob.value, abs=1e-6)


def test_incumbent_and_persistent_solves_give_the_same_optimum():
    rng = np.random.default_rng(2)
    p = random_problem(rng, n=8, nb=5)
    daqp, bnb = MIQPSolver(p, "daqp"), MIQPSolver(p, "bnb")
    for _ in range(5):
        f = 3.0 * rng.standard_normal(p.n_variables)
        fresh = solve_miqp(MIQP(p.H, f, p.A, p.lower, p.upper, p.lb, p.ub, binary=p.binary), solver="bnb")
        a = daqp.solve(f)
        b = bnb.solve(f, incumbent=rng.integers(0, 2, p.n_binary))
        c = bnb.solve(f, incumbent=fresh.z)  # the optimum itself as incumbent
        for res in (a, b, c):
            assert res.status is Status.OPTIMAL
            assert res.objective == pytest.approx(fresh.objective, abs=1e-7)
        assert c.nodes <= fresh.nodes + 1


def test_infeasible_and_node_limit_are_statuses():
    A = np.array([[1.0, 1.0]])
    p = MIQP(np.eye(2), [0.0, 0.0], A, [1.5], [1.6], binary=[0, 1])  # z0 + z1 in [1.5, 1.6] with binaries
    for solver in ("daqp", "bnb"):
        res = solve_miqp(p, solver=solver)
        assert res.status is Status.INFEASIBLE and np.isnan(res.z).all()
    milp = MIQP(None, [1.0, 1.0], A, [1.5], [1.6], binary=[0, 1])
    assert solve_miqp(milp).status is Status.INFEASIBLE
    rng = np.random.default_rng(0)
    big = random_problem(rng, n=12, nb=10, m=4)
    res = MIQPSolver(big, "bnb", {"max_nodes": 2}).solve()
    assert res.status in (Status.ITERATION_LIMIT, Status.INACCURATE, Status.OPTIMAL) and res.nodes <= 3
    if res.status is Status.INACCURATE:  # the node limit left an incumbent: integer-feasible, not proven
        assert np.isfinite(res.z).all() and np.array_equal(res.z[big.binary], np.round(res.z[big.binary]))


def test_bad_inputs_name_the_argument():
    with pytest.raises(InvalidParameterError, match="binary"):
        MIQP(np.eye(2), [0, 0], None, None, None, binary=[2])
    with pytest.raises(InvalidParameterError, match="H of MIQP"):
        MIQP(-np.eye(2), [0, 0], None, None, None, binary=[0])
    with pytest.raises(DimensionError, match="A of MIQP"):
        MIQP(np.eye(2), [0, 0], np.ones((1, 3)), [0], [1], binary=[0])
    p = MIQP(np.eye(2), [0, 0], None, None, None, binary=[0])
    with pytest.raises(InvalidParameterError, match="'solver'"):
        MIQPSolver(p, "highs")
    with pytest.raises(InvalidParameterError, match="'solver'"):
        MIQPSolver(p, "gurobi")
    with pytest.raises(DimensionError, match="incumbent"):
        MIQPSolver(p, "bnb").solve(incumbent=[1, 0, 1])
    with pytest.raises(InvalidParameterError, match="unknown key"):
        MIQPSolver(p, "daqp", {"max_iterations": 3})


def test_pickling_and_repr():
    rng = np.random.default_rng(1)
    p = random_problem(rng)
    q = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(q.binary, p.binary)
    assert solve_miqp(q).objective == pytest.approx(solve_miqp(p).objective, abs=1e-9)
    assert "4 binary" in repr(p)
