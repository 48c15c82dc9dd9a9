"""RobustMPC and ConstraintTighteningMPC: tightenings against closed-form support series, QPs against cvxpy."""

from __future__ import annotations

import numpy as np
import pytest
from support.robust_cases import case, stagewise_reference

import recede as rc

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def _box_tightened(S: rc.Polytope, M_list: list[np.ndarray], half: np.ndarray,
                   K: np.ndarray | None = None) -> rc.Polytope:
    """S minus sum_i M_i W (or K M_i W) for a centred box W, closed form: rows a, b - sum_i |a' K M_i| half."""
    A, b = np.asarray(S.A), np.asarray(S.b)
    D = A if K is None else A @ K
    shrink = sum((np.abs(D @ M) @ half for M in M_list), start=np.zeros(A.shape[0]))
    return rc.Polytope(A, b - shrink)


@pytest.mark.parametrize("name", ["notes", "mayne", "four"])
def test_constraint_tightening_matches_cvxpy_with_closed_form_sets(name: str) -> None:
    c = case(name)
    ctrl = rc.ConstraintTighteningMPC(c.plant, c.W, c.horizon, **c.kwargs())
    A_K = c.plant.A + c.plant.B @ ctrl.K
    half = (np.asarray(c.W.hi) - np.asarray(c.W.lo)) / 2
    N = ctrl.horizon
    powers = [np.linalg.matrix_power(A_K, i) for i in range(N + 1)]
    X = ctrl.constraint_sets["x"]
    U = ctrl.constraint_sets["u"]
    Xk = [_box_tightened(X, powers[:k], half) for k in range(N)]
    Uk = [_box_tightened(U, powers[:k], half, ctrl.K) for k in range(N)]
    XfN = _box_tightened(ctrl.terminal_set, powers[:N], half)
    for k in range(N):
        np.testing.assert_allclose(ctrl.tightened["x"][k].b, Xk[k].b, atol=1e-12)
        np.testing.assert_allclose(ctrl.tightened["u"][k].b, Uk[k].b, atol=1e-12)
    rng = np.random.default_rng(5)
    checked = 0
    for x in [c.x0, *(rng.uniform(-3, 3, ctrl.nx) for _ in range(15))]:
        sol = ctrl.replace().solve(x)
        if not sol.ok:
            continue
        u_ref, cost_ref = stagewise_reference(ctrl, x, Xk, Uk, XfN)
        np.testing.assert_allclose(sol.u, u_ref, atol=1e-5)
        assert sol.cost == pytest.approx(cost_ref, rel=1e-6, abs=1e-7)
        checked += 1
    assert checked >= 4
    assert ctrl.certificate().ok


@pytest.mark.parametrize("name", ["notes", "mayne"])
def test_robust_open_loop_matches_cvxpy(name: str) -> None:
    c = case(name, horizon=5)
    ctrl = rc.RobustMPC(c.plant, c.W, c.horizon, **c.kwargs())
    half = (np.asarray(c.W.hi) - np.asarray(c.W.lo)) / 2
    N = ctrl.horizon
    powers = [np.linalg.matrix_power(c.plant.A, i) for i in range(N + 1)]
    Xk = [_box_tightened(ctrl.constraint_sets["x"], powers[:k], half) for k in range(N)]
    for k in range(N):
        np.testing.assert_allclose(ctrl.tightened["x"][k].b, Xk[k].b, atol=1e-12)
    rng = np.random.default_rng(6)
    checked = 0
    for x in [c.x0, *(rng.uniform(-3, 3, 2) for _ in range(15))]:
        sol = ctrl.replace().solve(x)
        if not sol.ok:
            continue
        u_ref, cost_ref = stagewise_reference(ctrl, x, Xk, [ctrl.constraint_sets["u"]] * N, ctrl.terminal_set)
        np.testing.assert_allclose(sol.u, u_ref, atol=1e-5)
        assert sol.cost == pytest.approx(cost_ref, rel=1e-6, abs=1e-7)
        checked += 1
    assert checked >= 4
    cert = ctrl.certificate()
    assert cert.ok, cert


def test_open_loop_terminal_set_returns_every_shifted_plan() -> None:
    """Sampling check of what recursive feasibility needs: T + A^(N-1) W can be steered back into T."""
    c = case("notes", horizon=5)
    ctrl = rc.RobustMPC(c.plant, c.W, c.horizon, **c.kwargs())
    T = ctrl.terminal_set
    D = np.linalg.matrix_power(c.plant.A, ctrl.horizon - 1) @ c.W.vertices().T
    lp_u = np.linspace(-1, 1, 401)
    for t in T.vertices():
        for d in D.T:
            y = t + d
            nxt = c.plant.A @ y + np.outer(lp_u, c.plant.B[:, 0])
            assert T.contains(nxt, tol=1e-7).any()


def test_open_loop_terminal_set_empties_for_long_horizons() -> None:
    c = case("notes", horizon=12)
    with pytest.raises(rc.errors.InvalidParameterError, match="of RobustMPC is empty"):
        rc.RobustMPC(c.plant, c.W, c.horizon, **c.kwargs())


def test_constraint_tightening_applies_the_nominal_move() -> None:
    c = case("notes")
    ctrl = rc.ConstraintTighteningMPC(c.plant, c.W, c.horizon, **c.kwargs())
    sol = ctrl.solve(c.x0)
    np.testing.assert_allclose(sol.u, sol.U[0])
    np.testing.assert_allclose(sol.X[0], c.x0)
