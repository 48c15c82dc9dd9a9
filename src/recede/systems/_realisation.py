"""State-space realisations of transfer matrices, reduced to minimal order by orthogonal staircase forms.

``transfer_matrix_realisation(num, den, owner)`` realises each entry ``num[i][j] / den[i][j]`` of a
``ny x nu`` transfer matrix with :func:`scipy.signal.tf2ss` (controllable canonical form), stacks the entries
(block-diagonal ``A``; entry ``(i, j)`` driven by input ``j`` and read by output ``i``) and removes the
uncontrollable, then the unobservable part (Kalman decomposition by the staircase algorithm, orthogonal
similarity transforms only, ranks from SVDs). The result is minimal: its order is the McMillan degree.
The coefficients are polynomials in ``s`` or ``z`` (highest power first); the algebra is the same for both.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import describe
from ..errors import InvalidParameterError

__all__ = ["minimal_realisation", "reachable_part", "transfer_matrix_realisation"]

FloatArray = NDArray[np.float64]

#: Rank threshold of the staircase SVDs, relative to the Frobenius norm of ``[A, B]`` (or ``[A', C']``):
#: exact cancellations leave singular values near machine precision times that norm; a pole and a zero
#: that differ by more than about this fraction of it are kept.
RANK_RTOL = 1e-9


def reachable_part(A: FloatArray, B: FloatArray, rtol: float = RANK_RTOL) -> tuple[FloatArray, int]:
    """An orthogonal ``Z`` and the reachable dimension ``r``: in ``Z' A Z``, ``Z' B`` the first ``r`` states
    are controllable and the rest neither reach nor are reached from them (lower-left block ~ 0)."""
    n = A.shape[0]
    tol = rtol * max(float(np.linalg.norm(np.hstack([A, B]))), np.finfo(float).tiny)
    Z = np.eye(n)
    At = A.copy()
    block = B.copy()
    r = 0
    while r < n and block.size:
        U, s, _ = np.linalg.svd(block, full_matrices=True)
        rank = int(np.sum(s > tol))
        if rank == 0:
            break
        Q = np.eye(n)
        Q[r:, r:] = U
        At = Q.T @ At @ Q
        Z = Z @ Q
        block = At[r + rank:, r:r + rank]
        r += rank
    return Z, r


def minimal_realisation(A: FloatArray, B: FloatArray, C: FloatArray,
                        rtol: float = RANK_RTOL) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The controllable and observable part of ``(A, B, C)`` (D is unchanged by the reduction)."""
    Z, r = reachable_part(A, B, rtol)
    Zr = Z[:, :r]
    A, B, C = Zr.T @ A @ Zr, Zr.T @ B, C @ Zr
    W, o = reachable_part(A.T, C.T, rtol)  # observability is the dual's reachability
    Wo = W[:, :o]
    return Wo.T @ A @ Wo, Wo.T @ B, C @ Wo


def _polynomial(value: Any, where: str, owner: str) -> FloatArray:
    arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise InvalidParameterError(
            f"The transfer function given to {owner} has a malformed {where}: expected finite coefficients "
            f"(highest power first); got {describe(value)}.")
    return np.trim_zeros(arr, "f")


def transfer_matrix_realisation(num: Sequence[Sequence[Any]], den: Sequence[Sequence[Any]], owner: str
                                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """A minimal ``(A, B, C, D)`` of the ``ny x nu`` transfer matrix ``num[i][j] / den[i][j]``.

    Raises InvalidParameterError if an entry is improper or has a zero denominator.
    """
    import scipy.signal  # on first use: it takes about 1 s to import

    ny, nu = len(num), len(num[0]) if len(num) else 0
    D = np.zeros((ny, nu))
    blocks: list[tuple[int, int, FloatArray, FloatArray, FloatArray]] = []
    for i in range(ny):
        for j in range(nu):
            n_ij = _polynomial(num[i][j], f"numerator of entry ({i}, {j})", owner)
            d_ij = _polynomial(den[i][j], f"denominator of entry ({i}, {j})", owner)
            if d_ij.size == 0:
                raise InvalidParameterError(
                    f"The transfer function given to {owner} has a zero denominator in entry (output {i}, "
                    f"input {j}).")
            if n_ij.size > d_ij.size:
                raise InvalidParameterError(
                    f"The transfer function given to {owner} is improper in entry (output {i}, input {j}): "
                    f"numerator degree {n_ij.size - 1} > denominator degree {d_ij.size - 1}. A state-space "
                    "model needs deg(num) <= deg(den).")
            if n_ij.size == 0:
                continue
            if d_ij.size == 1:
                D[i, j] = n_ij[0] / d_ij[0]
                continue
            a, b, c, d = scipy.signal.tf2ss(n_ij, d_ij)
            D[i, j] = float(d[0, 0])
            blocks.append((i, j, a, b[:, 0], c[0]))
    n = sum(a.shape[0] for _, _, a, _, _ in blocks)
    A, B, C = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((ny, n))
    k = 0
    for i, j, a, b, c in blocks:
        m = a.shape[0]
        A[k:k + m, k:k + m], B[k:k + m, j], C[i, k:k + m] = a, b, c
        k += m
    if n:
        A, B, C = minimal_realisation(A, B, C)
    return A, B, C, D
