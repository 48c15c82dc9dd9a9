"""Shared QP cases for the qp tests."""

import numpy as np
import scipy.sparse as sp

from recede.qp import ParametricQP


def random_qp(seed: int, sparse: bool = False) -> ParametricQP:
    rng = np.random.default_rng(seed)
    nz, nth, nc = 6, 3, 8
    M = rng.normal(size=(nz, nz))
    H = M @ M.T + 0.5 * np.eye(nz)
    A = rng.normal(size=(nc, nz))
    wl = -rng.uniform(0.5, 2.0, nc)
    wu = rng.uniform(0.5, 2.0, nc)
    wl[0] = -np.inf  # a one-sided row
    wu[1] = np.inf
    S = rng.normal(size=(nc, nth)) * 0.3
    eq = np.zeros(nc, dtype=bool)
    eq[2] = True
    wl[2] = wu[2] = 0.1
    lb, ub = -np.ones(nz), np.ones(nz)
    ub[0] = np.inf
    return ParametricQP(
        H=sp.csc_matrix(H) if sparse else H, F=rng.normal(size=(nth, nz)), f0=rng.normal(size=nz),
        A=sp.csc_matrix(A) if sparse else A, wl=wl, Sl=S.copy(), wu=wu, Su=S, lb=lb, ub=ub, equality=eq,
        Y=np.eye(nth), y0=np.zeros(nth), c0=1.5,
    )


def assert_active_set_is_tight(qp: ParametricQP, theta: np.ndarray, z: np.ndarray, active, tol: float) -> None:
    """Every index names a bound (i < nz) or a row (nz + j) that is at one of its limits."""
    A = qp.A.toarray() if sp.issparse(qp.A) else np.asarray(qp.A)
    _, lo, hi = qp.vectors(theta)
    nz = qp.n_variables
    for i in active:
        if i < nz:
            value, limits = z[i], (qp.lb[i], qp.ub[i])
        else:
            j = i - nz
            assert np.any(A[j] != 0.0), f"index {i} names row {j}, which holds no decision variable"
            value, limits = A[j] @ z, (lo[j], hi[j])
        gap = min(abs(value - b) for b in limits if np.isfinite(b))
        assert gap <= tol * (1.0 + abs(value)), f"index {i}: value {value} is {gap:g} from its limits {limits}"
