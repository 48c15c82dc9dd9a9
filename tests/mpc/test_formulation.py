"""The transcription: both formulations give the same QP optimum, and expressions predict the model."""

import numpy as np
import pytest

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
