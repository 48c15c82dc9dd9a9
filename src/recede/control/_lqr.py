"""Discrete-time LQR: the algebraic Riccati equation and the optimal state-feedback gain."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .._validate import as_matrix, as_weight, checked_keywords
from ..errors import InvalidParameterError

__all__ = ["dare", "dlqr"]

FloatArray = NDArray[np.float64]

_PBH_TOL = 1e-8  # relative smallest singular value of [A - lambda I, B] below which a mode is uncontrollable


def _check(A: Any, B: Any, Q: Any, R: Any, owner: str) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    A = as_matrix(A, "A", owner=owner)
    nx = A.shape[0]
    A = as_matrix(A, "A", owner=owner, shape=(nx, nx), labels=("nx", "nx"))
    B = as_matrix(B, "B", owner=owner, shape=(nx, None), labels=("nx", "nu"))
    if A.size == 0 or B.size == 0:
        raise InvalidParameterError(f"A and B of {owner} must not be empty; got shapes {A.shape} and {B.shape}.")
    Q = as_weight(Q, "Q", owner=owner, size=nx, label="nx")
    R = as_weight(R, "R", owner=owner, size=B.shape[1], label="nu", definite=True)
    return A, B, Q, R


def _uncontrollable_unstable_mode(A: FloatArray, B: FloatArray) -> complex | None:
    """An eigenvalue of A with |lambda| >= 1 that fails the PBH rank test, or None."""
    nx = A.shape[0]
    scale = max(1.0, float(np.linalg.norm(np.hstack([A, B]), 2)))
    for lam in np.linalg.eigvals(A):
        if abs(lam) < 1.0 - 1e-9:
            continue
        sigma = np.linalg.svd(np.hstack([A - lam * np.eye(nx), B]), compute_uv=False)
        if sigma[nx - 1] < _PBH_TOL * scale:
            return complex(lam)
    return None


def _no_solution(A: FloatArray, B: FloatArray, owner: str, detail: str) -> InvalidParameterError:
    mode = _uncontrollable_unstable_mode(A, B)
    if mode is not None:
        lam = f"{mode.real:.4g}" if abs(mode.imag) < 1e-12 else f"{mode:.4g}"
        return InvalidParameterError(
            f"(A, B) of {owner} is not stabilisable: the eigenvalue {lam} of A (|lambda| = {abs(mode):.4g} >= 1) "
            "is uncontrollable (rank [A - lambda I, B] < nx), so no u = K x makes A + B K stable."
        )
    return InvalidParameterError(
        f"The DARE of {owner} has no stabilising solution: {detail}. (A, B) looks stabilisable, so (Q, A) "
        "probably has a mode on the unit circle that Q does not weight; make Q weight every marginal mode "
        "(e.g. Q positive definite)."
    )


def _solve(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, owner: str) -> tuple[FloatArray, FloatArray]:
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise _no_solution(A, B, owner, f"scipy.linalg.solve_discrete_are failed ({exc})") from exc
    if not np.all(np.isfinite(P)):
        raise _no_solution(A, B, owner, "the Riccati solution is not finite")
    P = 0.5 * (P + P.T)
    BtP = B.T @ P
    K = -np.linalg.solve(R + BtP @ B, BtP @ A)
    radius = float(np.max(np.abs(np.linalg.eigvals(A + B @ K))))
    if not radius < 1.0:
        raise _no_solution(A, B, owner, f"the closed-loop spectral radius max|eig(A + B K)| is {radius:.6g} >= 1")
    return K, P


@checked_keywords
def dare(A: Any, B: Any, Q: Any, R: Any) -> FloatArray:
    """The stabilising solution ``P`` of the discrete algebraic Riccati equation.

    ``P = A' P A - A' P B (R + B' P B)^{-1} B' P A + Q``, with ``A + B K`` stable for the
    gain ``K`` of :func:`dlqr`.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        State matrix.
    B : array_like, shape (nx, nu)
        Input matrix.
    Q : array_like, shape (nx, nx)
        State weight, symmetric positive semidefinite (a vector means a diagonal).
    R : array_like, shape (nu, nu)
        Input weight, symmetric positive definite (a vector means a diagonal).

    Returns
    -------
    P : ndarray, shape (nx, nx)
        Symmetric positive semidefinite.

    Raises
    ------
    DimensionError
        A matrix has the wrong shape.
    InvalidParameterError
        A matrix is not finite, Q is not PSD, R is not PD, (A, B) is not stabilisable, or the
        DARE has no stabilising solution (closed-loop spectral radius >= 1).
    """
    return _solve(*_check(A, B, Q, R, "dare"), "dare")[1]


@checked_keywords
def dlqr(A: Any, B: Any, Q: Any, R: Any) -> tuple[FloatArray, FloatArray]:
    """The infinite-horizon discrete LQR gain for ``x+ = A x + B u``, feedback ``u = K @ x``.

    Minimises ``sum_k x_k' Q x_k + u_k' R u_k``; ``K = -(R + B' P B)^{-1} B' P A`` with ``P``
    from :func:`dare`, so ``A + B K`` is stable (the sign is inside K).

    Parameters
    ----------
    A, B, Q, R : array_like
        As in :func:`dare`.

    Returns
    -------
    K : ndarray, shape (nu, nx)
        Stabilising feedback gain, ``u = K @ x``.
    P : ndarray, shape (nx, nx)
        Riccati solution; ``x' P x`` is the optimal cost from ``x``.

    Raises
    ------
    DimensionError, InvalidParameterError
        As :func:`dare`.
    """
    return _solve(*_check(A, B, Q, R, "dlqr"), "dlqr")
