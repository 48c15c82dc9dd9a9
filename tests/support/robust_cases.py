"""The robust-MPC examples the tests share, and independent cvxpy routes to their QPs.

Examples (``case(name)`` returns the plant, W and constructor keywords):

notes      the notes' stabilised double integrator: A = [[1, 1], [0, 1]], B = [[1], [0.5]], Q = I, R = 10,
           |w1| <= 0.01, |w2| <= 0.1, |x|_inf <= 5, |u| <= 1
mayne      Mayne, Seron, Rakovic 2005: A = [[1, 1], [0, 1]], B = [[0.5], [1]], Q = I, R = 0.01, N = 9,
           W the inf-ball 0.1, |u| <= 1, x2 <= 2, x0 = (-5, -2)
four       a 4-state, 2-input plant (two coupled double integrators, dt = 0.5), |x|_inf <= 4, |u| <= 1,
           W the box 0.02

The cvxpy routes share no code with recede.mpc: the disturbance-feedback one enforces every robust constraint at
every vertex sequence of W^N (no duality), the others take the tightened sets as data.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np

import recede as rc

CLARABEL = {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "max_iter": 500}


@dataclass(frozen=True)
class Case:
    plant: Any
    W: Any
    horizon: int
    weights: Any
    constraints: Any
    x0: np.ndarray
    X: Any
    U: Any

    def kwargs(self) -> dict[str, Any]:
        return {"weights": self.weights, "constraints": self.constraints}


def case(name: str, horizon: int | None = None) -> Case:
    if name == "notes":
        plant = rc.LinearSystem([[1, 1], [0, 1]], [[1], [0.5]], dt=1.0)
        W = rc.Box([-0.01, -0.1], [0.01, 0.1])
        X, U = rc.Box(-5 * np.ones(2), 5 * np.ones(2)), rc.Box([-1], [1])
        return Case(plant, W, horizon or 8, rc.Weights(x=[1, 1], u=[10], terminal="lqr"),
                    rc.Constraints(x=X, u=U), np.array([-4.0, 1.0]), X, U)
    if name == "mayne":
        plant = rc.LinearSystem([[1, 1], [0, 1]], [[0.5], [1]], dt=1.0)
        W = rc.Box(-0.1 * np.ones(2), 0.1 * np.ones(2))
        X = rc.Polytope([[0.0, 1.0]], [2.0])
        U = rc.Box([-1], [1])
        return Case(plant, W, horizon or 9, rc.Weights(x=[1, 1], u=[0.01], terminal="lqr"),
                    rc.Constraints(x=([-np.inf, -np.inf], [np.inf, 2.0]), u=U), np.array([-5.0, -2.0]), X, U)
    if name == "four":
        dt = 0.5
        Ac = np.array([[0, 1, 0, 0], [-0.5, 0, 0.5, 0], [0, 0, 0, 1], [0.5, 0, -0.5, 0]], dtype=float)
        Bc = np.array([[0, 0], [1, 0], [0, 0], [0, 1]], dtype=float)
        plant = rc.LinearSystem.from_continuous(Ac, Bc, dt=dt)
        W = rc.Box(-0.02 * np.ones(4), 0.02 * np.ones(4))
        X, U = rc.Box(-4 * np.ones(4), 4 * np.ones(4)), rc.Box(-np.ones(2), np.ones(2))
        return Case(plant, W, horizon or 6, rc.Weights(x=np.ones(4), u=[1, 1], terminal="lqr"),
                    rc.Constraints(x=X, u=U), np.array([2.5, 0.0, -2.0, 0.0]), X, U)
    raise KeyError(name)


def _rows(S: Any) -> tuple[np.ndarray, np.ndarray]:
    P = S if isinstance(S, rc.Polytope) else S.to_polytope()
    keep = np.isfinite(P.b)
    return np.asarray(P.A)[keep], np.asarray(P.b)[keep]


def _cost(x: Any, u: Any, Q: np.ndarray, R: np.ndarray, P: np.ndarray, N: int) -> Any:
    return sum(cp.quad_form(x[k], Q) + cp.quad_form(u[k], R) for k in range(N)) + cp.quad_form(x[N], P)


def _solve(problem: cp.Problem) -> None:
    problem.solve(solver="CLARABEL", **CLARABEL)
    assert problem.status == "optimal", problem.status


def tube_reference(ctrl: Any, x: np.ndarray) -> tuple[np.ndarray, float]:
    """TubeMPC's problem in cvxpy, from its sets: returns ``(u, cost)``."""
    s = ctrl._core.setup
    A, B, K, N = s.A, s.B, s.K, ctrl.horizon
    nx, nu = B.shape
    xb, ub = cp.Variable((N + 1, nx)), cp.Variable((N, nu))
    HX, hX = _rows(ctrl.tightened_state_set)
    HU, hU = _rows(ctrl.tightened_input_set)
    Hf, hf = _rows(ctrl.terminal_set)
    E = ctrl.error_set
    if isinstance(E, rc.sets.Zonotope):  # x - xbar_0 = c + G xi, |xi| <= 1
        xi = cp.Variable(E.n_generators)
        cons = [x - xb[0] == E.center + E.generators @ xi, cp.abs(xi) <= 1, Hf @ xb[N] <= hf]
    else:
        HE, hE = _rows(E)
        cons = [HE @ (x - xb[0]) <= hE, Hf @ xb[N] <= hf]
    for k in range(N):
        cons += [xb[k + 1] == A @ xb[k] + B @ ub[k], HX @ xb[k] <= hX, HU @ ub[k] <= hU]
    problem = cp.Problem(cp.Minimize(_cost(xb, ub, s.Qt, s.R, s.P_total, N)), cons)
    _solve(problem)
    return ub.value[0] + K @ (x - xb.value[0]), float(problem.value)


def stagewise_reference(ctrl: Any, x: np.ndarray, state_sets: list[Any], input_sets: list[Any],
                        terminal: Any) -> tuple[np.ndarray, float]:
    """A nominal-prediction QP with per-stage sets (RobustMPC, ConstraintTighteningMPC): ``(u, cost)``."""
    s = ctrl._core.setup
    A, B, N = s.A, s.B, ctrl.horizon
    nx, nu = B.shape
    xb, ub = cp.Variable((N + 1, nx)), cp.Variable((N, nu))
    Hf, hf = _rows(terminal)
    cons = [xb[0] == x, Hf @ xb[N] <= hf]
    for k in range(N):
        HX, hX = _rows(state_sets[k])
        HU, hU = _rows(input_sets[k])
        cons += [xb[k + 1] == A @ xb[k] + B @ ub[k], HX @ xb[k] <= hX, HU @ ub[k] <= hU]
    problem = cp.Problem(cp.Minimize(_cost(xb, ub, s.Qt, s.R, s.P_total, N)), cons)
    _solve(problem)
    return ub.value[0], float(problem.value)


def disturbance_feedback_reference(ctrl: Any, x: np.ndarray) -> tuple[np.ndarray, float]:
    """Disturbance-feedback MPC in cvxpy, robust rows enforced at every vertex sequence of W^N (no duality)."""
    s = ctrl._core.setup
    A, B, N = s.A, s.B, ctrl.horizon
    nx, nu = B.shape
    HX, hX = _rows(s.X)
    HU, hU = _rows(s.U)
    Hf, hf = _rows(ctrl.terminal_set)
    VW = np.asarray(s.W.vertices())
    v = cp.Variable((N, nu))
    M = {(i, j): cp.Variable((nu, nx)) for i in range(1, N) for j in range(i)}
    cons = []
    for seq in itertools.product(range(VW.shape[0]), repeat=N):
        w = VW[list(seq)]
        xk: Any = cp.Constant(x)
        for k in range(N):
            uk = v[k] + sum((M[(k, j)] @ w[j] for j in range(k)), start=np.zeros(nu))
            cons += [HX @ xk <= hX, HU @ uk <= hU]
            xk = A @ xk + B @ uk + w[k]
        cons.append(Hf @ xk <= hf)
    xb: list[Any] = [cp.Constant(x)]
    for k in range(N):
        xb.append(A @ xb[-1] + B @ v[k])
    cost = sum(cp.quad_form(xb[k], s.Qt) + cp.quad_form(v[k], s.R) for k in range(N)) + cp.quad_form(xb[N], s.P_total)
    problem = cp.Problem(cp.Minimize(cost), cons)
    _solve(problem)
    return v.value[0], float(problem.value)
