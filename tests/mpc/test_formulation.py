"""The transcription: both formulations give the same QP optimum, and expressions predict the model."""

import numpy as np
import pytest
import scipy.sparse as sp

import recede as rc
from support.tolerances import DAQP_PRIMAL_TOL, SAFETY

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def plant(seed=0, nv=1):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3)) * 0.5
    return rc.LinearSystem(A, rng.normal(size=(3, 2)), rng.normal(size=(2, 3)), dt=0.1,
                           Bv=rng.normal(size=(3, nv)), Dv=rng.normal(size=(2, nv)))


def make(formulation, **kw):
    return rc.LinearMPC(plant(), 6, control_horizon=4, formulation=formulation,
                        weights=rc.Weights(y=[1.0, 2.0], x=0.1, u=0.05, du=0.2, terminal="lqr"),
                        constraints=rc.Constraints(u=(-1, 1), du=0.5, y=(-2, 2), x=(-3, 3), soft={"y": 1e3}), **kw)


def test_layout_uses_only_needed_blocks():
    mpc = make("condensed")
    lay = mpc.layout
    assert (lay.x.stop, lay.r.stop - lay.r.start, lay.u_prev.stop - lay.u_prev.start) == (3, 12, 2)
    assert lay.v.stop - lay.v.start == 7  # v_0..v_N
    reg = rc.LinearMPC(rc.LinearSystem(np.eye(2), np.eye(2), dt=1.0), 4, weights=rc.Weights(x=1, u=1))
    assert reg.layout.r is None and reg.layout.u_prev is None and reg.layout.v is None and reg.layout.size == 2


@pytest.mark.parametrize("delay", [0, 2])
def test_condensed_and_sparse_agree(delay):
    dense, sparse = make("condensed", input_delay=delay), make("sparse", input_delay=delay)
    assert sparse.qp.is_sparse and not dense.qp.is_sparse
    rng = np.random.default_rng(3)
    solved = 0
    for _ in range(6):
        x = rng.normal(size=dense.nx) * 0.5
        kw = dict(r=rng.normal(size=(3, 2)), u_prev=rng.normal(size=2) * 0.3, v=rng.normal(size=(4, 1)))
        a, b = dense.solve(x, **kw), sparse.solve(x, **kw)
        assert a.status is b.status
        if not a.ok:
            continue
        solved += 1
        # two DAQP solves at its default primal tolerance: 10x that
        np.testing.assert_allclose(a.U, b.U, atol=SAFETY * DAQP_PRIMAL_TOL)
        np.testing.assert_allclose(a.X, b.X, atol=SAFETY * DAQP_PRIMAL_TOL)
        np.testing.assert_allclose(a.Y, b.Y, atol=SAFETY * DAQP_PRIMAL_TOL)
        assert a.cost == pytest.approx(b.cost, rel=SAFETY * DAQP_PRIMAL_TOL, abs=1e-8)
    assert solved >= 4


def test_predictions_follow_the_model():
    mpc = make("condensed")
    model = mpc.model
    x = np.array([0.3, -0.2, 0.1])
    v = np.array([[0.2], [0.1], [-0.3]])
    sol = mpc.solve(x, r=[0.5, -0.5], u_prev=[0.1, 0.0], v=v)
    vk = lambda k: v[min(k, len(v) - 1)]
    xs = [x]
    for k in range(mpc.horizon):
        xs.append(model.step(xs[-1], sol.U[k], v=vk(k)))
    np.testing.assert_allclose(sol.X, xs, atol=1e-10)
    np.testing.assert_allclose(sol.Y, [model.output(xk, v=vk(k)) for k, xk in enumerate(xs)], atol=1e-10)


def test_cost_equals_design_objective():
    mpc = make("condensed")
    x, r, up, v = np.array([0.3, -0.2, 0.1]), np.array([0.5, -0.5]), np.array([0.1, 0.0]), np.array([0.2])
    sol = mpc.solve(x, r=r, u_prev=up, v=v)
    X, Y, U = sol.X, sol.Y, sol.U
    dU = np.diff(np.vstack([up, U]), axis=0)
    J = sum((Y[k] - r) @ mpc.Qy @ (Y[k] - r) + X[k] @ mpc.Qx @ X[k] for k in range(1, 7))
    J += sum(U[k] @ mpc.Ru @ U[k] + dU[k] @ mpc.Rdu @ dU[k] for k in range(6))
    J += X[6] @ mpc.P @ X[6] + 1e3 * sol.slack ** 2
    assert sol.cost == pytest.approx(J, rel=1e-9)


def test_rows_without_inputs_are_checked():
    # y_1 = x1 + x2 cannot be changed by u_0 for the double integrator: a violation is INFEASIBLE
    di = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=1.0)
    for formulation in ("condensed", "sparse"):
        for solver in ("daqp", "osqp"):
            mpc = rc.LinearMPC(di, 3, weights=rc.Weights(y=1, u=1), constraints=rc.Constraints(y=(-1, 1)),
                               formulation=formulation, solver=solver)
            assert mpc.solve([0.0, 3.0]).status is rc.Status.INFEASIBLE, (formulation, solver)
            assert mpc.solve([0.0, 0.5]).ok


def _box_as_polytope(lo, hi):
    n = len(lo)
    return rc.Polytope(np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([hi, -np.asarray(lo)]))


@pytest.mark.parametrize("field", ["y", "x"])
@pytest.mark.parametrize("formulation, solver", [("condensed", "daqp"), ("sparse", "osqp"), ("sparse", "daqp")])
def test_soft_polytope_equals_the_same_soft_bounds(field, formulation, solver):
    """A box written as a Polytope and softened is the softened bounds: same move, plan, cost and slack."""
    lo, hi = ({"y": (np.array([-0.4, -0.5]), np.array([0.3, 0.6])),
               "x": (np.array([-0.5, -0.6, -0.4]), np.array([0.5, 0.4, 0.6]))})[field]

    def mpc(value):
        cons = rc.Constraints(u=(-1, 1), **{field: value}, soft={field: 50.0})
        return rc.LinearMPC(plant(), 6, control_horizon=4, formulation=formulation, solver=solver,
                            weights=rc.Weights(y=[1.0, 2.0], x=0.1, u=0.05, terminal="lqr"), constraints=cons)

    bounds, poly = mpc((lo, hi)), mpc(_box_as_polytope(lo, hi))
    hard = rc.LinearMPC(plant(), 6, control_horizon=4, formulation=formulation, solver=solver,
                        weights=rc.Weights(y=[1.0, 2.0], x=0.1, u=0.05, terminal="lqr"),
                        constraints=rc.Constraints(u=(-1, 1), **{field: _box_as_polytope(lo, hi)}))
    rng = np.random.default_rng(7)
    used = 0
    for _ in range(8):
        x = rng.normal(size=3) * 1.5
        kw = dict(r=rng.normal(size=2) * 0.3, v=rng.normal(size=1) * 0.3)
        a, b = bounds.solve(x, **kw), poly.solve(x, **kw)
        assert a.ok and b.ok  # soft: always feasible
        np.testing.assert_allclose(b.U, a.U, atol=1e-6)
        assert b.cost == pytest.approx(a.cost, rel=1e-7, abs=1e-8)
        assert b.slack == pytest.approx(a.slack, rel=1e-6, abs=1e-7)
        if a.slack > 1e-3:
            used += 1
            # the polytope rows really are relaxed: the hard polytope cannot reach this plan
            assert not hard.solve(x, **kw).ok or hard.solve(x, **kw).cost > a.cost + 1e-6
    assert used >= 2  # the slack is in use at several states


# -- the builder on its own (robust controllers give it expressions with offsets c != 0) ----------------------
def test_builder_rows_hold_exactly_where_the_expression_is_within_bounds():
    from recede.mpc._formulation import Expression, QPBuilder
    rng = np.random.default_rng(11)
    nz, nth, rows = 4, 3, 5
    for sparse in (False, True):
        S = rng.normal(size=(rows, nz))
        e = Expression(sp.csr_matrix(S) if sparse else S, rng.normal(size=(rows, nth)), rng.normal(size=rows))
        z, theta = rng.normal(size=nz), rng.normal(size=nth)
        np.testing.assert_allclose(e.evaluate(z, theta), S @ z + e.T @ theta + e.c, atol=1e-12)
        lo, hi = np.array([-1.0, -np.inf, -0.5, -2.0, -np.inf]), np.array([1.0, 0.5, np.inf, 2.0, np.inf])
        b = QPBuilder(nz, nth, sparse)
        b.bound(e, lo, hi)
        b.equal(Expression(e.S[:2], e.T[:2], e.c[:2]))
        qp = b.finish(np.full(nz, -np.inf), np.full(nz, np.inf))
        assert qp.n_constraints == 4 + 2  # the row with no finite bound is left out
        assert qp.equality.tolist() == [False] * 4 + [True] * 2
        A = qp.A.toarray() if sparse else qp.A
        for _ in range(20):  # row i of the QP holds iff the expression's row is within its bounds
            z, theta = rng.normal(size=nz) * 2, rng.normal(size=nth)
            _, lower, upper = qp.vectors(theta)
            value = e.evaluate(z, theta)
            keep = np.isfinite(lo) | np.isfinite(hi)
            np.testing.assert_allclose(A[:4] @ z - lower[:4], value[keep] - lo[keep], atol=1e-10)
            np.testing.assert_allclose(upper[:4] - A[:4] @ z, hi[keep] - value[keep], atol=1e-10)
            np.testing.assert_allclose(A[4:] @ z - lower[4:], value[:2], atol=1e-10)  # = 0 is S z + T th + c = 0
            np.testing.assert_allclose(upper[4:], lower[4:], atol=0)


def test_qp_data_types_follow_the_formulation():
    for cons in (rc.Constraints(u=(-1, 1), y=(-2, 2)), None):
        dense = rc.LinearMPC(plant(), 4, weights=rc.Weights(y=1.0, u=0.1), constraints=cons)
        assert type(dense.qp.H) is np.ndarray and type(dense.qp.A) is np.ndarray  # not np.matrix, not sparse
        assert not dense.qp.equality.any()
        sparse = rc.LinearMPC(plant(), 4, weights=rc.Weights(y=1.0, u=0.1), constraints=cons, formulation="sparse")
        assert sp.issparse(sparse.qp.H) and sp.issparse(sparse.qp.A)
        assert int(sparse.qp.equality.sum()) == 4 * 3  # the dynamics x_k = A x_{k-1} + B u_{k-1} + Bv v
    bare = rc.LinearMPC(plant(), 4, weights=rc.Weights(y=1.0, u=0.1))
    assert bare.qp.A.shape == (0, bare.qp.n_variables)


@pytest.mark.parametrize("du", [(-0.1, np.inf), (-np.inf, 0.1), rc.Polytope([[1.0, 1.0], [-1.0, -1.0]], [0.1, 0.1])])
def test_input_increment_bounds_alone_bring_u_prev_in(du):
    """Without a du weight, a one-sided du bound or a du polytope still needs u_prev in theta."""
    mpc = rc.LinearMPC(plant(), 4, weights=rc.Weights(y=1.0, u=0.01), constraints=rc.Constraints(du=du))
    assert mpc.layout.u_prev is not None
    x = np.array([2.0, -1.0, 1.5])
    far = np.array([3.0, 4.0])
    u = mpc(x, r=[0.0, 0.0], u_prev=far, v=[0.0])
    d = u - far
    if isinstance(du, rc.Polytope):
        assert np.all(du.A @ d <= du.b + 1e-7)
    else:
        assert np.all(d >= du[0] - 1e-7) and np.all(d <= du[1] + 1e-7)
    assert not np.allclose(u, mpc(x, r=[0.0, 0.0], u_prev=-far, v=[0.0]), atol=1e-3)


@pytest.mark.parametrize("formulation", ["condensed", "sparse"])
def test_delay_prediction_adds_the_measured_disturbance_over_the_queue(formulation):
    """x_0 of the prediction is x(t+d): the queued inputs and v(t)..v(t+d-1) act on the plant first."""
    d = 2
    mpc = make(formulation, input_delay=d)
    model = mpc.model
    rng = np.random.default_rng(5)
    x, queue = rng.normal(size=3) * 0.3, rng.normal(size=(d, 2)) * 0.2
    v = np.array([[0.4], [-0.3], [0.2], [0.1]])  # v(t), v(t+1), ...: the last row is held
    sol = mpc.solve(np.concatenate([x, queue.ravel()]), r=[0.2, -0.1], u_prev=queue[-1], v=v)
    assert sol.ok
    vk = lambda k: v[min(k, len(v) - 1)]
    xs = [x]
    for j in range(d):
        xs.append(model.step(xs[-1], queue[j], v=vk(j)))
    np.testing.assert_allclose(sol.X[0], xs[-1], atol=1e-10)
    for k in range(mpc.horizon):  # and on from there with the planned moves
        xs.append(model.step(xs[-1], sol.U[k], v=vk(d + k)))
    np.testing.assert_allclose(sol.X, xs[d:], atol=1e-9)
