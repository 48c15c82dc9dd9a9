"""Published numbers: Rakovic et al. (2005), MPT3's own tests, Mayne et al. (2005), and the notes' examples.

Sources (the papers themselves were not at hand; the data below is as quoted by these public sources):

- RKKM05: S. V. Rakovic, E. C. Kerrigan, K. I. Kouramas, D. Q. Mayne, "Invariant approximations of the
  minimal robust positively invariant set", IEEE TAC 50(3), 2005, example (15): x+ = [[1, 1], [0, 1]] x +
  [1, 1]' u + w, u = -[1.17, 1.03] x, ||w||_inf <= 1. The Polyhedra.jl documentation example "Minimal Robust
  Positively Invariant Set" computes alpha_o(10) and states "We obtain alpha ~ 1.9e-5 like in [RKKM05]";
  MATLAB/Python reproductions (WestlifeX/Solo_walking, "epsilon = 5e-5 # error threshold as in the paper")
  use epsilon = 5e-5 with that example.
- MPT3 (kvasnica/mpt3, source/mpt/tests/ui/ltisystem/test_ltisystem_LQRSet_01_pass.m and
  test_ltisystem_CinfSet_01_pass.m) on MPT's Double_Integrator model (A = [[1, 1], [0, 1]], B = [1, 0.5]',
  |x_i| <= 5, |u| <= 1, Q = I, R = 1; as in MPT's models/Double_Integrator.m): the H-representations those
  tests assert, copied as data.
- MSR05: D. Q. Mayne, M. M. Seron, S. V. Rakovic, "Robust model predictive control of constrained linear
  systems with bounded disturbances", Automatica 41(2), 2005, Section 4.1 as quoted by the
  LinearMPCOverNetworks tube-MPC example: A = [[1, 1], [0, 1]], B = [0.5, 1]', Q = I, R = 0.01, N = 9,
  ||w||_inf <= 0.1, |u| <= 1, x2 <= 2. No numbers printed for its sets were found, so the test checks the
  tube ingredients by independent routes instead.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

import recede as rc
from recede.sets import (
    control_invariant_set,
    disturbance_reachable_sets,
    is_invariant,
    maximal_invariant_set,
    minimal_invariant_set,
)
from recede.sets._reachability import rakovic_parameters
from support.set_checks import facet_margins
from support.tolerances import SET_TOL

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

A_DI = np.array([[1.0, 1.0], [0.0, 1.0]])
B_DI = np.array([[1.0], [0.5]])


def directions(n, k=200, seed=0):
    rng = np.random.default_rng(seed)
    D = np.vstack([np.eye(n), -np.eye(n), rng.normal(size=(k, n))])
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def lp_support(A, b, D):
    """max d'x over {A x <= b} by scipy's linprog, one LP per direction (independent of recede)."""
    out = []
    for d in D:
        res = linprog(-d, A_ub=A, b_ub=b, bounds=[(None, None)] * A.shape[1], method="highs")
        assert res.status == 0
        out.append(-res.fun)
    return np.array(out)


def box_vertices(half):
    return np.array(list(itertools.product(*[(-h, h) for h in half])), dtype=float)


def series_support(A_cl, Wv, D, terms):
    """sum_{i < terms} h_W((A^i)' d) with W given by its vertices: the support of F_terms, exactly."""
    total = np.zeros(D.shape[0])
    P = np.eye(A_cl.shape[0])
    for _ in range(terms):
        total += np.max(D @ P @ Wv.T, axis=1)
        P = A_cl @ P
    return total


# ---------------------------------------------------------------------------------- RKKM 2005
RKKM_A = A_DI - np.array([[1.0], [1.0]]) @ np.array([[1.17, 1.03]])
RKKM_W = rc.Box(-np.ones(2), np.ones(2))


def test_rkkm05_closed_loop_matrix():
    np.testing.assert_allclose(RKKM_A, [[-0.17, -0.03], [-1.17, -0.03]], atol=1e-15)


def test_rkkm05_alpha_for_s_10_and_epsilon_5e_5():
    """alpha_o(10) ~ 1.9e-5 (RKKM05, as quoted by Polyhedra.jl); epsilon = 5e-5 selects s = 10."""
    s, alpha = rakovic_parameters(RKKM_A, RKKM_W, 5e-5)
    assert s == 10
    assert round(alpha, 6) == pytest.approx(1.9e-5, abs=1e-12)
    # alpha_o(s) by its definition, with the box support in closed form: max_i h_W((A^s)' f_i) / g_i
    As = np.linalg.matrix_power(RKKM_A, 10)
    direct = max(np.abs(As.T @ f).sum() for f in np.vstack([np.eye(2), -np.eye(2)]))
    assert alpha == pytest.approx(direct, rel=1e-12)
    assert direct == pytest.approx(1.919e-5, rel=1e-3)
    # s is the first admissible one: s = 9 fails the test alpha <= eps / (eps + M(s))
    M9 = series_support(RKKM_A, box_vertices([1, 1]), np.vstack([np.eye(2), -np.eye(2)]), 9).max()
    a9 = max(np.abs(np.linalg.matrix_power(RKKM_A, 9).T @ f).sum() for f in np.vstack([np.eye(2), -np.eye(2)]))
    assert a9 > 5e-5 / (5e-5 + M9)


def test_rkkm05_outer_approximation_is_invariant_and_epsilon_close():
    eps = 5e-5
    E = minimal_invariant_set(RKKM_A, RKKM_W, eps)
    cert = is_invariant(E, RKKM_A, RKKM_W)
    assert cert.ok, cert.worst
    D = directions(2)
    hE = lp_support(np.asarray(E.A), np.asarray(E.b), D)
    Wv = box_vertices([1, 1])
    lower = series_support(RKKM_A, Wv, D, 10)                    # F_10, inside F_inf
    upper = series_support(RKKM_A, Wv, D, 60)                    # F_inf to ~1e-30
    assert np.all(hE >= upper - 1e-9)                            # contains the mRPI
    assert np.all(hE <= lower / (1 - 1.919e-5) * (1 + 1e-9))     # (1 - alpha)^-1 F_s exactly
    assert np.all(hE <= upper + eps * np.abs(D).sum(axis=1) + 1e-12)  # inside F_inf + eps B_inf


# ------------------------------------------------------------------------------ MPT3 test values
def mpt_double_integrator():
    return rc.LinearSystem(A_DI, B_DI, dt=1.0), rc.Box([-5, -5], [5, 5]), rc.Box([-1], [1])


def assert_same_set(P, A, b, k=300):
    D = directions(2, k, seed=3)
    np.testing.assert_allclose(P.support(D), lp_support(np.asarray(A, float), np.asarray(b, float), D),
                               atol=1e-9, rtol=1e-9)


def test_mpt3_lqr_set():
    """test_ltisystem_LQRSet_01_pass: the maximal invariant set of the LQR loop inside X and U."""
    _, X, _ = mpt_double_integrator()
    K, _ = rc.dlqr(A_DI, B_DI, np.eye(2), 1.0)
    S = maximal_invariant_set(A_DI + B_DI @ K, X & rc.Polytope(np.vstack([K, -K]), [1, 1]))
    A_good = [[0.135017323795083, -0.280916176928742], [-0.135017323795083, 0.280916176928742],
              [-0.00533643109831478, -0.529404762529574], [0.00533643109831478, 0.529404762529574],
              [-0.519754007452359, -0.939957536022068], [0.519754007452359, 0.939957536022068]]
    assert_same_set(S, A_good, np.ones(6))
    assert S.n_constraints == 6


def test_mpt3_control_invariant_set():
    """test_ltisystem_CinfSet_01_pass, first case: X and U from the model."""
    plant, X, U = mpt_double_integrator()
    C = control_invariant_set(plant, X, U)
    A_good = [[-1, -6], [1, 6], [-1, -5], [1, 5], [-1, -4], [1, 4], [-1, -3], [1, 3], [-1, -2], [1, 2],
              [-1, -1], [1, 1], [-1, 0], [1, 0]]
    b_good = [18.5, 18.5, 15, 15, 12, 12, 9.5, 9.5, 7.5, 7.5, 6, 6, 5, 5]
    assert_same_set(C, A_good, b_good)


def test_mpt3_control_invariant_set_with_state_set():
    """test_ltisystem_CinfSet_01_pass, second case: X = [-5, 10] x [-5, 1]."""
    plant, _, U = mpt_double_integrator()
    C = control_invariant_set(plant, rc.Box([-5, -5], [10, 1]), U)
    H = np.array([
        [-0.707106781186547, -0.707106781186547, 4.24264068711928],
        [-0.316227766016838, -0.948683298050514, 3.00416377715996],
        [-0.196116135138184, -0.98058067569092, 2.94174202707276],
        [-0.14142135623731, -0.989949493661167, 3.18198051533946],
        [-0.124034734589208, -0.992277876713668, 3.34893783390863],
        [-0.164398987305357, -0.986393923832144, 3.04138126514911],
        [-0.242535625036333, -0.970142500145332, 2.910427500436],
        [-0.447213595499958, -0.894427190999916, 3.35410196624968],
        [1, 0, 10], [0, 1, 1], [-1, 0, 5]])
    assert_same_set(C, H[:, :2], H[:, 2])


def test_mpt3_control_invariant_set_with_input_set():
    """test_ltisystem_CinfSet_01_pass, third case: U = [-0.5, 0.5]."""
    plant, X, _ = mpt_double_integrator()
    C = control_invariant_set(plant, X, rc.Box([-0.5], [0.5]))
    half = np.array([
        [0.110431526074847, 0.993883734673619, 2.04298323238466],
        [0.124034734589208, 0.992277876713668, 1.98455575342733],
        [0.14142135623731, 0.989949493661167, 1.94454364826301],
        [0.164398987305357, 0.986393923832144, 1.93168810083795],
        [0.196116135138184, 0.98058067569092, 1.96116135138184],
        [0.242535625036333, 0.970142500145332, 2.06155281280883],
        [0.316227766016838, 0.948683298050514, 2.29265130362207],
        [0.447213595499958, 0.894427190999916, 2.79508497187474],
        [0.707106781186547, 0.707106781186547, 3.88908729652601],
        [1, 0, 5]])
    H = np.vstack([half, half * [-1, -1, 1]])                  # MPT's rows come in +- pairs
    assert_same_set(C, H[:, :2], H[:, 2])


# --------------------------------------------------------------------------------- MSR 2005
def test_msr05_tube_ingredients():
    """Mayne, Seron, Rakovic (2005) Section 4.1 data: the mRPI of the LQR loop, checked by simulation
    (every vertex of W, every step) and by LP; the tightened constraints and a terminal set exist."""
    A, B = A_DI, np.array([[0.5], [1.0]])
    K, _ = rc.dlqr(A, B, np.eye(2), 0.01)
    A_cl = A + B @ K
    W = rc.Box(-0.1 * np.ones(2), 0.1 * np.ones(2))
    Z = minimal_invariant_set(A_cl, W, 1e-4)
    assert is_invariant(Z, A_cl, W).ok
    # vertex propagation: A_cl v + w stays in Z for every vertex v of Z and w of W
    succ = (Z.vertices() @ A_cl.T)[:, None, :] + box_vertices([0.1, 0.1])[None, :, :]
    assert Z.contains(succ.reshape(-1, 2), tol=1e-9).all()
    # error trajectories from e0 = 0 under random vertex disturbances stay in Z
    rng = np.random.default_rng(5)
    e = np.zeros((200, 2))
    for _ in range(60):
        e = e @ A_cl.T + rng.choice([-0.1, 0.1], size=(200, 2))
        assert Z.contains(e, tol=1e-9).all()
    X = rc.Polytope([[0.0, 1.0]], [2.0]) & rc.Box([-50, -50], [50, 50])
    Xt = X - Z                                                 # tightened state constraints
    hKZ = float(np.max(np.abs(Z.vertices() @ K.T)))            # h_{KZ}: U - K Z = {|u| <= 1 - hKZ}
    assert Xt.contains([0.0, 0.0]) and hKZ < 1.0              # the tightened sets keep the origin inside
    assert lp_support(np.asarray(Xt.A), np.asarray(Xt.b), np.array([[0.0, 1.0]]))[0] == pytest.approx(
        2.0 - Z.support([0.0, 1.0]), abs=1e-9)
    Ut = rc.Box([-(1 - hKZ)], [1 - hKZ])
    Xf = maximal_invariant_set(A_cl, Xt & rc.Polytope(np.vstack([K, -K]), [1 - hKZ, 1 - hKZ]))
    assert not Xf.is_empty() and is_invariant(Xf, A_cl, U=Ut, K=K).ok


# --------------------------------------------------------------------------------- the notes
def test_notes_mrpi_by_vertex_propagation():
    """The notes' MRPI example: A_cl O + W inside O at every vertex pair, O inside X, and every vertex
    pushed out by 0.5 % leaves X under a worst-case vertex disturbance sequence (brute-force simulation)."""
    K, _ = rc.dlqr(A_DI, B_DI, 0.1 * np.eye(2), 1.0)
    A_cl = A_DI + B_DI @ K
    Wv = box_vertices([0.3, 0.3])
    H = np.vstack([np.eye(2), -np.eye(2), K, -K])
    h = np.r_[5, 5, 5, 5, 1, 1.0]
    O = maximal_invariant_set(A_cl, rc.Polytope(H, h), rc.Box(-0.3 * np.ones(2), 0.3 * np.ones(2)))
    V = O.vertices()
    succ = (V @ A_cl.T)[:, None, :] + Wv[None, :, :]
    assert O.contains(succ.reshape(-1, 2), tol=1e-9).all()
    assert np.all(V @ H.T <= h + 1e-9)
    for v in V:
        x0 = 1.005 * v
        worst = False
        for t in range(40):
            for i in range(H.shape[0]):
                x = x0.copy()
                for j in range(t):
                    x = A_cl @ x + Wv[np.argmax(Wv @ (H[i] @ np.linalg.matrix_power(A_cl, t - 1 - j)))]
                worst |= bool(H[i] @ x > h[i])
            if worst:
                break
        assert worst, v
    # the figures recorded in docs/benchmarks.md (ours, not published): 14 facets, area 16.70; each facet is
    # irredundant by far more than the set tolerance (measured: >= 0.061), so the count does not rest on round-off
    assert O.n_constraints == 14
    assert facet_margins(O).min() > 1e6 * SET_TOL
    assert ConvexHull(V).volume == pytest.approx(16.70, abs=0.01)


def test_notes_limiting_drs_by_vertex_propagation():
    """The notes' limiting-DRS example: E_k by exact vertex propagation (hull of A V + W vertices) matches
    disturbance_reachable_sets, and the epsilon mRPI approximation brackets the limit."""
    K, _ = rc.dlqr(A_DI, B_DI, np.eye(2), 10.0)
    A_cl = A_DI + B_DI @ K
    W = rc.Box([-0.01, -0.1], [0.01, 0.1])
    Wv = box_vertices([0.01, 0.1])
    D = directions(2, 100, seed=4)
    E = disturbance_reachable_sets(A_cl, W, 15)
    V = np.zeros((1, 2))
    for k in range(1, 16):
        V = (V @ A_cl.T)[:, None, :] + Wv[None, :, :]
        V = V.reshape(-1, 2)
        V = V[ConvexHull(V).vertices]
        np.testing.assert_allclose(E[k].support(D), np.max(D @ V.T, axis=1), atol=1e-12)
    eps = 1e-4
    F = minimal_invariant_set(A_cl, W, eps)
    hF = F.support(D)
    limit = series_support(A_cl, Wv, D, 400)
    assert np.all(hF >= limit - 1e-12)
    assert np.all(hF <= limit + eps * np.abs(D).sum(axis=1))
    assert np.all(hF >= E[15].support(D) - 1e-12)
