"""The HiGHS LP adapter against scipy.optimize.linprog: values, statuses, warm-started batches."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from recede.errors import DimensionError, InvalidParameterError
from recede.qp import LinearProgram, LPResult, Status, solve_lp
from support.tolerances import HIGHS_FEAS_TOL, SAFETY

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

LP_TOL = SAFETY * HIGHS_FEAS_TOL  # both routes are HiGHS at its default feasibility tolerance
FAST = settings(derandomize=True, max_examples=50, deadline=None)


def random_lp(seed, m=8, n=3, p=0):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(m, n))
    x_feas = rng.normal(size=n)
    b = A @ x_feas + rng.uniform(0.1, 1.0, size=m)
    E = rng.normal(size=(p, n))
    e = E @ x_feas
    return rng.normal(size=n), A, b, E, e


@FAST
@given(seed=st.integers(0, 2**31 - 1), p=st.integers(0, 2))
def test_matches_linprog_with_box_bounds(seed, p):
    c, A, b, E, e = random_lp(seed, p=p)
    kw = {"A_eq": E, "b_eq": e} if p else {}
    ours = solve_lp(c, A, b, bounds=(-5.0, 5.0), **kw)
    ref = linprog(c, A_ub=A, b_ub=b, bounds=[(-5, 5)] * 3, method="highs", **kw)
    assert ref.status == 0 and ours.status is Status.OPTIMAL
    np.testing.assert_allclose(ours.value, ref.fun, rtol=LP_TOL, atol=LP_TOL)
    np.testing.assert_allclose(c @ ours.x, ours.value, atol=1e-8)
    assert np.all(A @ ours.x <= b + LP_TOL)
    if p:
        np.testing.assert_allclose(E @ ours.x, e, atol=LP_TOL)


@FAST
@given(seed=st.integers(0, 2**31 - 1))
def test_free_variables_and_status_agree_with_linprog(seed):
    c, A, b, _, _ = random_lp(seed, m=5, n=3)
    ours = solve_lp(c, A, b)  # free variables (scipy's default is x >= 0)
    ref = linprog(c, A_ub=A, b_ub=b, bounds=(None, None), method="highs")
    if ref.status == 2:  # linprog maps HiGHS' "unbounded or infeasible" to 2; these LPs are feasible
        feasible = linprog(np.zeros(3), A_ub=A, b_ub=b, bounds=(None, None), method="highs")
        assert feasible.status == 0
        expected = Status.UNBOUNDED
    else:
        expected = {0: Status.OPTIMAL, 3: Status.UNBOUNDED}[ref.status]
    assert ours.status is expected
    if expected is Status.OPTIMAL:
        np.testing.assert_allclose(ours.value, ref.fun, rtol=LP_TOL, atol=LP_TOL)
    else:
        assert ours.value == -np.inf and np.isnan(ours.x).all()


@FAST
@given(seed=st.integers(0, 2**31 - 1), p=st.integers(0, 2))
def test_sparse_constraints_give_the_dense_optimum(seed, p):
    import scipy.sparse as sp
    c, A, b, E, e = random_lp(seed, m=10, n=4, p=p)
    x_feas = np.linalg.lstsq(E, e, rcond=None)[0] if p else np.zeros(4)
    A[np.abs(A) < 0.5] = 0.0  # some structural zeros, and rows that keep a point feasible
    b = A @ x_feas + np.abs(b - A @ x_feas) + 0.1
    kw = {"A_eq": sp.csc_array(E), "b_eq": e} if p else {}
    ours = solve_lp(c, sp.csr_array(A), b, bounds=(-5.0, 5.0), **kw)
    ref = linprog(c, A_ub=A, b_ub=b, bounds=[(-5, 5)] * 4, method="highs", **({"A_eq": E, "b_eq": e} if p else {}))
    assert ref.status == 0 and ours.status is Status.OPTIMAL
    np.testing.assert_allclose(ours.value, ref.fun, rtol=LP_TOL, atol=LP_TOL)
    assert np.all(A @ ours.x <= b + LP_TOL) and np.all(np.abs(ours.x) <= 5.0 + LP_TOL)
    if p:
        np.testing.assert_allclose(E @ ours.x, e, atol=LP_TOL)
        mixed = solve_lp(c, A, b, bounds=(-5.0, 5.0), **kw)  # dense inequalities, sparse equalities
        np.testing.assert_allclose(mixed.value, ref.fun, rtol=LP_TOL, atol=LP_TOL)


def test_sparse_constraints_statuses_and_validation():
    import scipy.sparse as sp
    no_rows = solve_lp([1.0, -1.0], sp.csr_array((0, 2)), [], bounds=([0, 0], [1, 2]))
    assert no_rows.status is Status.OPTIMAL and no_rows.value == pytest.approx(-2.0, abs=LP_TOL)
    eq_infeasible = solve_lp([1.0], sp.csr_array((0, 1)), [], A_eq=sp.csr_array([[1.0], [1.0]]), b_eq=[0.0, 1.0])
    assert eq_infeasible.status is Status.INFEASIBLE and eq_infeasible.value == np.inf
    unbounded = solve_lp([-1.0, 0.0], sp.csr_array([[-1.0, 0.0]]), [0.0])
    assert unbounded.status is Status.UNBOUNDED and unbounded.value == -np.inf
    with pytest.raises(InvalidParameterError, match="^A_ub of solve_lp must not contain NaN"):
        solve_lp([1.0], sp.csr_array([[np.nan]]), [1.0])
    with pytest.raises(InvalidParameterError, match="^A_eq of solve_lp must not contain NaN"):
        solve_lp([1.0], [[1.0]], [1.0], A_eq=sp.csr_array([[np.inf]]), b_eq=[0.0])
    with pytest.raises(DimensionError, match=r"^A_eq of solve_lp must have shape \(p, n\) = \(any, 2\)"):
        solve_lp([1.0, 1.0], [[1.0, 0.0]], [1.0], A_eq=sp.csr_array([[1.0, 0.0, 1.0]]), b_eq=[0.0])
    with pytest.raises(DimensionError, match="^A_ub of solve_lp must have n=1 columns"):
        solve_lp([1.0], sp.csr_array([[1.0, 2.0]]), [1.0])


def test_infeasible_and_unbounded_statuses():
    infeasible = solve_lp([1.0, 0.0], [[1.0, 0.0], [-1.0, 0.0]], [0.0, -1.0])
    assert infeasible.status is Status.INFEASIBLE and infeasible.value == np.inf
    assert linprog([1, 0], A_ub=[[1, 0], [-1, 0]], b_ub=[0, -1], bounds=(None, None)).status == 2
    unbounded = solve_lp([-1.0, 0.0], [[-1.0, 0.0]], [0.0])
    assert unbounded.status is Status.UNBOUNDED and unbounded.value == -np.inf
    # infeasible with a cost that would be unbounded (HiGHS may say "unbounded or infeasible")
    both = solve_lp([-1.0, -1.0], [[0.0, 1.0], [0.0, -1.0]], [0.0, -1.0])
    assert both.status is Status.INFEASIBLE
    eq_infeasible = solve_lp([1.0], np.zeros((0, 1)), [], A_eq=[[1.0], [1.0]], b_eq=[0.0, 1.0])
    assert eq_infeasible.status is Status.INFEASIBLE
    assert isinstance(infeasible, LPResult)


def test_infinite_rows_and_empty_inequalities():
    res = solve_lp([1.0, 1.0], [[-1.0, 0.0], [0.0, -1.0], [1.0, 1.0]], [0.0, 0.0, np.inf])
    assert res.status is Status.OPTIMAL and res.value == pytest.approx(0.0)
    res = solve_lp([1.0, -1.0], np.zeros((0, 2)), [], bounds=([0, 0], [1, 2]))
    assert res.value == pytest.approx(-2.0)


@FAST
@given(seed=st.integers(0, 2**31 - 1))
def test_batch_reuses_the_model_and_matches_one_shot(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(12, 3))
    b = rng.uniform(0.5, 2.0, size=12)
    lp = LinearProgram(A, b, bounds=(-3, 3))
    costs = rng.normal(size=(6, 3))
    values, statuses = lp.minimize_many(costs)
    for c, v, s in zip(costs, values, statuses):
        ref = linprog(c, A_ub=A, b_ub=b, bounds=(-3, 3), method="highs")
        assert s is Status.OPTIMAL
        np.testing.assert_allclose(v, ref.fun, rtol=LP_TOL, atol=LP_TOL)
    # change some right-hand sides, then the costs again
    b2 = b.copy()
    b2[:4] = -b[:4] * 0.1
    lp.set_b_ub(b2[:4], rows=[0, 1, 2, 3])
    np.testing.assert_array_equal(lp.b_ub, b2)
    res = lp.solve(costs[0])
    ref = linprog(costs[0], A_ub=A, b_ub=b2, bounds=(-3, 3), method="highs")
    if ref.status == 0:
        np.testing.assert_allclose(res.value, ref.fun, rtol=LP_TOL, atol=LP_TOL)
    else:
        assert res.status is Status.INFEASIBLE


def test_batch_stops_early_when_infeasible():
    lp = LinearProgram([[1.0], [-1.0]], [0.0, -1.0])
    values, statuses = lp.minimize_many(np.ones((4, 1)))
    assert statuses == [Status.INFEASIBLE] * 4 and np.all(values == np.inf)


def test_validation_names_the_argument():
    with pytest.raises(InvalidParameterError, match="b_ub"):
        solve_lp([1.0], [[1.0]], [np.nan])
    with pytest.raises(InvalidParameterError, match="A_ub"):
        solve_lp([1.0], [[np.inf]], [1.0])
    with pytest.raises(InvalidParameterError, match="b_ub"):
        solve_lp([1.0], [[1.0]], [-np.inf])
    with pytest.raises(DimensionError, match="A_ub"):
        solve_lp([1.0, 2.0], [[1.0, 2.0, 3.0]], [1.0])
    with pytest.raises(DimensionError, match="b_ub"):
        solve_lp([1.0], [[1.0]], [1.0, 2.0])
    with pytest.raises(InvalidParameterError, match="c"):
        solve_lp([np.nan], [[1.0]], [1.0])
    with pytest.raises(InvalidParameterError, match="b_eq"):
        solve_lp([1.0], [[1.0]], [1.0], A_eq=[[1.0]])
    with pytest.raises(InvalidParameterError, match="bounds"):
        solve_lp([1.0], [[1.0]], [1.0], bounds=(1.0, 0.0))
    lp = LinearProgram([[1.0]], [1.0])
    with pytest.raises(DimensionError, match="c"):
        lp.solve([1.0, 2.0])
    with pytest.raises(InvalidParameterError, match="b_ub"):
        lp.set_b_ub([np.nan])
    assert "LinearProgram(n=1" in repr(lp)


def test_highs_stays_silent(capfd):
    import highspy

    highspy.Highs()  # the banner was swallowed when recede.qp was imported
    solve_lp([1.0], [[-1.0]], [0.0])
    LinearProgram([[-1.0]], [0.0]).solve([1.0])
    assert "HiGHS" not in capfd.readouterr().out


@FAST
@given(seed=st.integers(0, 2**31 - 1))
def test_added_rows_match_linprog_on_all_rows(seed):
    """add_rows on a live model (its basis kept) gives linprog's optima over all rows, with an equality row
    present; set_b_ub then addresses the added rows by their inequality index."""
    rng = np.random.default_rng(seed)
    x0 = rng.normal(size=3)
    A = rng.normal(size=(8, 3))
    b = A @ x0 + rng.uniform(0.1, 1.0, size=8)
    E = rng.normal(size=(1, 3))
    e = E @ x0
    lp = LinearProgram(A[:5], b[:5], bounds=(-4, 4), A_eq=E, b_eq=e)
    costs = rng.normal(size=(4, 3))
    lp.minimize_many(costs)                                   # warm the basis first
    lp.add_rows(A[5:], b[5:])
    assert lp.n_inequalities == 8
    np.testing.assert_array_equal(lp.b_ub, b)
    values, statuses, X = lp.minimize_many(costs, return_x=True)
    for c, v, s, x in zip(costs, values, statuses, X):
        ref = linprog(c, A_ub=A, b_ub=b, A_eq=E, b_eq=e, bounds=(-4, 4), method="highs")
        assert ref.status == 0 and s is Status.OPTIMAL
        np.testing.assert_allclose(v, ref.fun, rtol=LP_TOL, atol=LP_TOL)
        np.testing.assert_allclose(c @ x, v, atol=1e-9)
        assert np.all(A @ x <= b + LP_TOL)
    b2 = b.copy()
    b2[6] -= 0.5                                              # an added row, by its inequality index
    lp.set_b_ub([b2[6]], rows=[6])
    res = lp.solve(costs[0])
    ref = linprog(costs[0], A_ub=A, b_ub=b2, A_eq=E, b_eq=e, bounds=(-4, 4), method="highs")
    if ref.status == 0:
        np.testing.assert_allclose(res.value, ref.fun, rtol=LP_TOL, atol=LP_TOL)
    else:
        assert res.status is Status.INFEASIBLE


def test_add_rows_validation_and_tolerance_option():
    lp = LinearProgram([[1.0, 0.0]], [1.0], tolerance=1e-10)
    assert lp._highs.getOptionValue("primal_feasibility_tolerance")[1] == 1e-10
    lp.add_rows(np.zeros((0, 2)), [])                         # nothing to add
    assert lp.n_inequalities == 1
    with pytest.raises(DimensionError, match="A_ub of LinearProgram.add_rows"):
        lp.add_rows([[1.0, 0.0, 0.0]], [1.0])
    with pytest.raises(InvalidParameterError, match="b_ub of LinearProgram.add_rows"):
        lp.add_rows([[1.0, 0.0]], [-np.inf])
    with pytest.raises(InvalidParameterError, match="b_ub of LinearProgram.add_rows"):
        lp.add_rows([[1.0, 0.0]], [np.nan])
    with pytest.raises(InvalidParameterError, match="rows of LinearProgram.set_b_ub"):
        lp.set_b_ub([1.0], rows=[3])
    with pytest.raises(InvalidParameterError, match="tolerance"):
        LinearProgram([[1.0]], [1.0], tolerance=0.0)
    lp.add_rows([[-1.0, 0.0]], [np.inf])                      # +inf: a row that never binds
    values, statuses, X = lp.minimize_many([[0.0, 0.0], [-1.0, 0.0]], return_x=True)
    assert statuses == [Status.OPTIMAL, Status.OPTIMAL] and values[1] == pytest.approx(-1.0)
    lp.add_rows([[-1.0, 0.0]], [-2.0])                        # now infeasible: x1 <= 1 and x1 >= 2
    values, statuses, X = lp.minimize_many([[0.0, 0.0], [1.0, 0.0]], return_x=True)
    assert statuses == [Status.INFEASIBLE] * 2 and np.isnan(X).all()
