"""terminal_set="mpi": invariance by LP, MPC = LQR inside it, recursive feasibility in closed loop."""

import numpy as np
import pytest
from scipy.optimize import linprog

import recede as rc
from recede.errors import InvalidParameterError

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[0.5], [1.0]])


def make(horizon=5, **kw):
    plant = rc.LinearSystem(A, B, dt=1.0)
    cons = dict(u=(-1.0, 1.0), x=(-5.0, 5.0), terminal_set="mpi")
    cons.update(kw)
    return rc.LinearMPC(plant, horizon, weights=rc.Weights(x=1.0, u=0.3, terminal="lqr"),
                        constraints=rc.Constraints(**cons))


def test_mpi_set_is_invariant_and_admissible():
    mpc = make()
    S = mpc.terminal_set
    K, _ = rc.dlqr(A, B, np.eye(2), np.array([[0.3]]))
    Acl = A + B @ K
    for a, b in zip(S.A, S.b):  # max a' Acl x over S must not exceed b (independent LP route)
        res = linprog(-(a @ Acl), A_ub=S.A, b_ub=S.b, bounds=[(None, None)] * 2, method="highs")
        assert res.status == 0 and -res.fun <= b + 1e-7
    for row in (K, -K):  # |K x| <= 1 and |x| <= 5 over S
        res = linprog(-row[0], A_ub=S.A, b_ub=S.b, bounds=[(None, None)] * 2, method="highs")
        assert -res.fun <= 1.0 + 1e-7
    for i in range(2):
        for sign in (1.0, -1.0):
            c = np.zeros(2)
            c[i] = -sign
            assert -linprog(c, A_ub=S.A, b_ub=S.b, bounds=[(None, None)] * 2, method="highs").fun <= 5 + 1e-7


def test_inside_the_terminal_set_mpc_is_lqr():
    mpc = make()
    K, _ = rc.dlqr(A, B, np.eye(2), np.array([[0.3]]))
    rng = np.random.default_rng(0)
    inside = [x for x in rng.uniform(-5, 5, size=(400, 2)) if mpc.terminal_set.contains(x)]
    assert len(inside) > 20
    for x in inside[:40]:
        np.testing.assert_allclose(mpc(x), K @ x, atol=1e-7)


def test_recursive_feasibility_in_closed_loop():
    mpc = make()
    plant = mpc.model
    rng = np.random.default_rng(1)
    starts = [x for x in rng.uniform(-5, 5, size=(300, 2)) if mpc.solve(x).ok][:25]
    assert len(starts) >= 15
    for x in starts:
        for _ in range(25):
            sol = mpc.solve(x)
            assert sol.ok, f"lost feasibility at {x}"
            assert abs(sol.u[0]) <= 1 + 1e-9 and np.all(np.abs(x) <= 5 + 1e-7)
            x = plant.step(x, sol.u)
    # infeasible starts exist (the set is bounded by the horizon), so the check above could fail
    assert any(not mpc.solve(x).ok for x in rng.uniform(-5, 5, size=(300, 2)))


def test_mpi_rejects_what_it_cannot_honour():
    with pytest.raises(InvalidParameterError, match="du constraints"):
        make(du=0.5)
    plant = rc.LinearSystem(A, B, dt=1.0)
    with pytest.raises(InvalidParameterError, match="Ru"):
        rc.LinearMPC(plant, 3, weights=rc.Weights(x=1.0, du=1.0),
                     constraints=rc.Constraints(u=(-1, 1), terminal_set="mpi"))
    with pytest.warns(rc.errors.RecedeWarning, match="recursive feasibility"):
        rc.LinearMPC(plant, 4, control_horizon=2, weights=rc.Weights(x=1.0, u=1.0),
                     constraints=rc.Constraints(u=(-1, 1), x=(-5, 5), terminal_set="mpi"))
