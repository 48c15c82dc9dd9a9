"""The same parametric QPs on every backend, against cvxpy + Clarabel as the independent route."""

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from recede.qp import BACKENDS, ParametricQP, Status, make_backend
from support.qp_cases import assert_active_set_is_tight, random_qp
from support.tolerances import DAQP_PRIMAL_TOL, OSQP_EPS, SAFETY
from recede.errors import InvalidParameterError

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


# What each backend was asked for: DAQP's default primal tolerance (10x), OSQP's polished eps (100x: ADMM's eps
# bounds residuals, not the distance to the optimum)
BACKEND_TOL = {"daqp": SAFETY * DAQP_PRIMAL_TOL, "osqp": 100 * OSQP_EPS}


def reference(qp: ParametricQP, theta):
    H = qp.H.toarray() if sp.issparse(qp.H) else qp.H
    A = qp.A.toarray() if sp.issparse(qp.A) else qp.A
    f, lo, hi = qp.vectors(theta)
    z = cp.Variable(qp.n_variables)
    cons = []
    fin_lb, fin_ub = np.isfinite(qp.lb), np.isfinite(qp.ub)
    cons += [z[fin_lb] >= qp.lb[fin_lb], z[fin_ub] <= qp.ub[fin_ub]]
    for i in range(qp.n_constraints):
        if np.isfinite(lo[i]):
            cons.append(A[i] @ z >= lo[i])
        if np.isfinite(hi[i]):
            cons.append(A[i] @ z <= hi[i])
    prob = cp.Problem(cp.Minimize(0.5 * cp.quad_form(z, cp.psd_wrap(H)) + f @ z), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    return prob.status, z.value


@pytest.mark.parametrize("solver", sorted(BACKENDS))
@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_backend_matches_clarabel(solver, sparse, seed):
    qp = random_qp(seed, sparse)
    backend = make_backend(qp, solver)
    rng = np.random.default_rng(100 + seed)
    for _ in range(3):  # repeated solves exercise the warm start
        theta = rng.normal(size=qp.n_parameters)
        status, z_ref = reference(qp, theta)
        res = backend.solve(theta)
        if status != "optimal":
            assert res.status is Status.INFEASIBLE
            continue
        assert res.status is Status.OPTIMAL
        np.testing.assert_allclose(res.z, z_ref, atol=BACKEND_TOL[solver])
        f = qp.vectors(theta)[0]
        H = qp.H.toarray() if sp.issparse(qp.H) else qp.H
        assert res.objective == pytest.approx(0.5 * res.z @ H @ res.z + f @ res.z, abs=1e-6)
        assert res.solve_time > 0.0
        assert all(0 <= i < qp.n_variables + qp.n_constraints for i in res.active)


@pytest.mark.parametrize("solver", sorted(BACKENDS))
def test_infeasible_is_reported_then_recovers(solver):
    nz = 2
    qp = ParametricQP(
        H=np.eye(nz), F=np.zeros((1, nz)), f0=np.zeros(nz), A=np.array([[1.0, 1.0]]),
        wl=np.array([-np.inf]), Sl=np.zeros((1, 1)), wu=np.array([0.0]), Su=np.array([[1.0]]),
        lb=-np.ones(nz), ub=np.ones(nz), equality=np.zeros(1, dtype=bool), Y=np.zeros((1, 1)),
        y0=np.zeros(1), c0=0.0,
    )
    backend = make_backend(qp, solver)
    assert backend.solve(np.array([-5.0])).status is Status.INFEASIBLE  # x1 + x2 <= -5 with |x| <= 1
    ok = backend.solve(np.array([1.0]))
    assert ok.status is Status.OPTIMAL
    np.testing.assert_allclose(ok.z, [0, 0], atol=1e-7)


def test_unknown_solver_and_option():
    qp = random_qp(0)
    with pytest.raises(InvalidParameterError, match="'solver'"):
        make_backend(qp, "gurobi")
    with pytest.raises(InvalidParameterError, match="unknown key"):
        make_backend(qp, "daqp", {"not_a_setting": 1})


def _with_theta_only_rows(qp: ParametricQP, at: tuple[int, ...]) -> ParametricQP:
    """``qp`` with rows that hold no decision variable (conditions on theta alone) inserted before rows ``at``."""
    A = qp.A.toarray() if sp.issparse(qp.A) else np.asarray(qp.A)
    rows = [np.asarray(v) for v in (A, qp.wl, qp.Sl, qp.wu, qp.Su, qp.equality)]
    for j in sorted(at, reverse=True):
        extra = (np.zeros(qp.n_variables), -50.0, 0.1 * np.ones(qp.n_parameters), 50.0,
                 0.1 * np.ones(qp.n_parameters), False)
        rows = [np.insert(r, j, e, axis=0) for r, e in zip(rows, extra)]
    A2, wl, Sl, wu, Su, eq = rows
    return ParametricQP(H=qp.H, F=qp.F, f0=qp.f0, A=sp.csc_matrix(A2) if sp.issparse(qp.A) else A2, wl=wl,
                        Sl=Sl, wu=wu, Su=Su, lb=qp.lb, ub=qp.ub, equality=eq.astype(bool), Y=qp.Y, y0=qp.y0,
                        c0=qp.c0)


@pytest.mark.parametrize("solver", sorted(BACKENDS))
@pytest.mark.parametrize("seed", range(6))
def test_active_set_names_tight_constraints_with_theta_only_rows(solver, seed):
    base = random_qp(seed)
    qp = _with_theta_only_rows(base, (0, 3, base.n_constraints))
    assert qp.n_constraints == base.n_constraints + 3
    backend, plain = make_backend(qp, solver), make_backend(base, solver)
    rng = np.random.default_rng(200 + seed)
    nz = qp.n_variables
    moved = {j: j + sum(j >= a for a in (0, 3)) for j in range(base.n_constraints)}  # base row -> row in qp
    checked = 0
    for _ in range(4):
        theta = rng.normal(size=qp.n_parameters)
        res, ref = backend.solve(theta), plain.solve(theta)
        assert res.status is ref.status
        if res.status is not Status.OPTIMAL:
            continue
        assert_active_set_is_tight(qp, theta, res.z, res.active, 1e-6)
        if solver == "daqp":  # the same working set as without the extra rows, in the new numbering
            want = sorted(i if i < nz else nz + moved[i - nz] for i in ref.active)
            assert sorted(res.active) == want
        checked += len(res.active)
    assert checked > 0
