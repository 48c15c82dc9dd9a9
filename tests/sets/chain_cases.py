"""Shared problems for the tests of recede.sets at 4 to 8 states: chains of double integrators, references."""

import functools
import itertools

import numpy as np
from scipy.optimize import linprog

import recede as rc
from recede.sets import Polytope, maximal_invariant_set


def chain_loop(blocks: int, both: bool = False, v_max: float = 5.0, coupling: float = 0.05):
    n = 2 * blocks
    A, B = np.zeros((n, n)), np.zeros((n, blocks))
    for i in range(blocks):
        A[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[1.0, 1.0], [0.0, 1.0]]
        B[2 * i:2 * i + 2, i] = [0.5, 1.0]
        if i + 1 < blocks:
            A[2 * (i + 1), 2 * i + 1] = coupling
            if both:
                A[2 * i, 2 * (i + 1) + 1] = coupling
    K, _ = rc.dlqr(A, B, np.eye(n), np.eye(blocks))
    hi = np.tile([5.0, v_max], blocks)
    X = rc.Box(-hi, hi) & rc.Polytope(np.vstack([K, -K]), np.ones(2 * blocks))
    return A + B @ K, X, rc.Box(-0.2 * np.ones(n), 0.2 * np.ones(n))


def chain_mrpi(blocks: int, both: bool = False, v_max: float = 5.0) -> Polytope:
    A_cl, X, W = chain_loop(blocks, both, v_max)
    S = maximal_invariant_set(A_cl, X, W)
    return Polytope(S.A, S.b)  # a fresh set: nothing cached from the iteration


@functools.lru_cache(maxsize=None)
def two_way_six_state() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, b, V)`` of the 6-state two-way chain's MRPI (|velocity| <= 2) and its exhaustive vertex list,
    computed once per test session (read-only arrays); build a fresh ``Polytope(A, b)`` from them."""
    P = chain_mrpi(3, both=True, v_max=2.0)
    A, b = np.array(P.A), np.array(P.b)
    V = exhaustive_vertices(A, b)
    for arr in (A, b, V):
        arr.flags.writeable = False
    return A, b, V


def exhaustive_vertices(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Every feasible intersection of n rows, duplicates merged: the reference (independent of Qhull)."""
    m, n = A.shape
    found = []
    combos = itertools.combinations(range(m), n)
    while True:
        chunk = np.array(list(itertools.islice(combos, 50_000)))
        if chunk.size == 0:
            break
        M = A[chunk]
        ok = np.linalg.cond(M) < 1e10
        X = np.linalg.solve(M[ok], b[chunk[ok]][..., None])[..., 0]
        found.append(X[np.all(X @ A.T <= b + 1e-9 * np.abs(b).max(), axis=1)])
    V = np.vstack(found)
    V = V[np.lexsort(V.T[::-1])]
    keep = [0]
    for i in range(1, V.shape[0]):
        if np.min(np.max(np.abs(V[keep] - V[i]), axis=1)) > 1e-7 * np.abs(V).max():
            keep.append(i)
    return V[keep]


def hausdorff(V: np.ndarray, W: np.ndarray) -> float:
    D = np.max(np.abs(V[:, None, :] - W[None, :, :]), axis=2)
    return float(max(D.min(axis=0).max(), D.min(axis=1).max()))


def lp_support(A: np.ndarray, b: np.ndarray, d: np.ndarray) -> float:
    res = linprog(-d, A_ub=A, b_ub=b, bounds=[(None, None)] * A.shape[1], method="highs")
    assert res.status == 0
    return -res.fun


def unit_directions(n: int, k: int, seed: int = 0) -> np.ndarray:
    D = np.random.default_rng(seed).normal(size=(k, n))
    return D / np.linalg.norm(D, axis=1, keepdims=True)


