"""Tests of recede.control.dare and dlqr."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from recede.control import dare, dlqr
from recede.errors import DimensionError, InvalidParameterError, RecedeError, UnknownParameterError

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def _riccati_recursion(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, steps: int = 5000) -> np.ndarray:
    """P_{k+1} = Q + A' P_k A - A' P_k B (R + B' P_k B)^{-1} B' P_k A from P_0 = Q (value iteration)."""
    P = Q.copy()
    for _ in range(steps):
        BtP = B.T @ P
        P = Q + A.T @ P @ A - (BtP @ A).T @ np.linalg.solve(R + BtP @ B, BtP @ A)
        P = 0.5 * (P + P.T)
    return P


def _spectral_radius(M: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def test_scalar_closed_form() -> None:
    # A = B = Q = R = 1: P^2 - P - 1 = 0, so P is the golden ratio and K = -P / (1 + P).
    K, P = dlqr([[1.0]], [[1.0]], [[1.0]], [[1.0]])
    golden = (1.0 + np.sqrt(5.0)) / 2.0
    assert_allclose(P, [[golden]], rtol=1e-12)
    assert_allclose(K, [[-golden / (1.0 + golden)]], rtol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_dlqr_matches_long_riccati_recursion(seed: int) -> None:
    rng = np.random.default_rng(seed)
    nx, nu = 4, 2
    A = rng.normal(size=(nx, nx))  # typically unstable
    B = rng.normal(size=(nx, nu))
    M = rng.normal(size=(nx, nx))
    Q = M @ M.T + 0.1 * np.eye(nx)
    R = np.diag(rng.uniform(0.5, 2.0, size=nu))
    K, P = dlqr(A, B, Q, R)
    assert K.shape == (nu, nx) and P.shape == (nx, nx)
    P_iter = _riccati_recursion(A, B, Q, R)
    assert_allclose(P, P_iter, rtol=1e-7, atol=1e-9)
    K_iter = -np.linalg.solve(R + B.T @ P_iter @ B, B.T @ P_iter @ A)
    assert_allclose(K, K_iter, rtol=1e-6, atol=1e-9)
    assert _spectral_radius(A + B @ K) < 1.0  # u = K x stabilises
    assert_allclose(P, P.T, atol=0.0)
    assert np.linalg.eigvalsh(P).min() > 0.0
    residual = A.T @ P @ A - P + Q + A.T @ P @ B @ K
    assert_allclose(residual, 0.0, atol=1e-8 * max(1.0, np.abs(P).max()))


def test_dare_is_dlqr_p_and_psd_q_works() -> None:
    A = np.array([[1.0, 0.1], [0.0, 1.0]])
    B = np.array([[0.005], [0.1]])
    Q = np.diag([1.0, 0.0])  # PSD only; (Q, A) detectable
    P = dare(A, B, Q, 0.1)
    K, P2 = dlqr(A, B, Q, 0.1)
    assert_allclose(P, P2)
    assert_allclose(P, _riccati_recursion(A, B, Q, np.array([[0.1]]), steps=20000), rtol=1e-7)
    assert _spectral_radius(A + B @ K) < 1.0


def test_vector_weights_mean_diagonals() -> None:
    A, B = np.array([[1.1, 0.2], [0.0, 0.9]]), np.array([[1.0, 0.0], [0.0, 1.0]])
    K1, P1 = dlqr(A, B, [1.0, 2.0], [0.5, 3.0])
    K2, P2 = dlqr(A, B, np.diag([1.0, 2.0]), np.diag([0.5, 3.0]))
    assert_allclose(K1, K2)
    assert_allclose(P1, P2)


def test_cost_of_the_lqr_law_is_x_p_x() -> None:
    rng = np.random.default_rng(7)
    A, B = np.array([[1.2, 1.0], [0.0, 0.8]]), np.array([[0.0], [1.0]])
    Q, R = np.eye(2), np.array([[0.3]])
    K, P = dlqr(A, B, Q, R)
    x0 = rng.normal(size=2)
    x, cost = x0.copy(), 0.0
    for _ in range(400):
        u = K @ x
        cost += x @ Q @ x + u @ R @ u
        x = A @ x + B @ u
    assert_allclose(cost, x0 @ P @ x0, rtol=1e-10)


def test_matches_python_control() -> None:
    control = pytest.importorskip("control")
    rng = np.random.default_rng(11)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 2))
    Q, R = np.eye(3), np.diag([1.0, 2.0])
    K, P = dlqr(A, B, Q, R)
    K_ctrl, P_ctrl, _ = control.dlqr(A, B, Q, R)  # python-control uses u = -K x
    assert_allclose(K, -np.asarray(K_ctrl), rtol=1e-8, atol=1e-10)
    assert_allclose(P, np.asarray(P_ctrl), rtol=1e-8, atol=1e-10)


_A = np.array([[1.0, 1.0], [0.0, 1.0]])
_B = np.array([[0.0], [1.0]])

BAD_INPUTS = [
    (lambda: dlqr(_A, np.ones((3, 1)), np.eye(2), 1.0), DimensionError,
     r"B of dlqr must have shape \(nx, nu\) = \(2, any\); got shape \(3, 1\)"),
    (lambda: dlqr(np.ones((2, 3)), _B, np.eye(2), 1.0), DimensionError, r"A of dlqr must have shape \(nx, nx\)"),
    (lambda: dlqr(_A, _B, np.eye(3), 1.0), DimensionError, "Q of dlqr must be nx=2x2"),
    (lambda: dlqr(_A, _B, np.eye(2), np.eye(2)), DimensionError, "R of dlqr must be nu=1x1"),
    (lambda: dlqr([[np.nan, 1.0], [0.0, 1.0]], _B, np.eye(2), 1.0), InvalidParameterError, "A of dlqr .*NaN"),
    (lambda: dlqr(_A, [[np.inf], [1.0]], np.eye(2), 1.0), InvalidParameterError, "B of dlqr .*infinite"),
    (lambda: dlqr(_A, _B, [[1.0, 0.0], [0.0, np.nan]], 1.0), InvalidParameterError, "Q of dlqr .*NaN"),
    (lambda: dlqr(_A, _B, np.diag([1.0, -0.3]), 1.0), InvalidParameterError,
     r"Q of dlqr must be symmetric positive semidefinite \(min eigenvalue -0.3\)"),
    (lambda: dlqr(_A, _B, [[1.0, 2.0], [0.0, 1.0]], 1.0), InvalidParameterError, "Q of dlqr must be symmetric"),
    (lambda: dlqr(_A, _B, np.eye(2), 0.0), InvalidParameterError, "R of dlqr must be symmetric positive definite"),
    (lambda: dlqr(_A, _B, np.eye(2), -1.0), InvalidParameterError, "R of dlqr must be symmetric positive definite"),
    (lambda: dare(_A, _B, np.eye(2), [[0.0]]), InvalidParameterError, "R of dare must be symmetric positive definite"),
    (lambda: dlqr(_A, _B, "eye", 1.0), InvalidParameterError, "Q of dlqr must be numeric"),
    (lambda: dlqr(_A, _B, np.eye(2), 1.0, method="schur"), UnknownParameterError, "'method'"),
    (lambda: dare(_A, _B, np.eye(2), 1.0, S=0.0), UnknownParameterError, "'S'"),
    # (A, B) not stabilisable: the unstable mode 2 is not reached by B
    (lambda: dlqr(np.diag([2.0, 0.5]), [[0.0], [1.0]], np.eye(2), 1.0), InvalidParameterError,
     r"\(A, B\) of dlqr is not stabilisable: the eigenvalue 2 of A"),
    (lambda: dare(np.diag([1.0, 0.5]), [[0.0], [1.0]], np.eye(2), 1.0), InvalidParameterError,
     r"\(A, B\) of dare is not stabilisable"),
    (lambda: dlqr([[2.0]], [[0.0]], [[1.0]], [[1.0]]), InvalidParameterError, "not stabilisable"),
    # stabilisable, but the marginal mode 1 is not weighted by Q: no stabilising DARE solution
    (lambda: dlqr(np.diag([1.0, 0.5]), [[1.0], [1.0]], np.diag([0.0, 1.0]), 1.0), InvalidParameterError,
     r"The DARE of dlqr has no stabilising solution: .*spectral radius"),
    (lambda: dlqr(_A, _B, np.zeros((2, 2)), 1.0), InvalidParameterError, "no stabilising solution"),
]


@pytest.mark.parametrize(("make", "error", "match"), BAD_INPUTS)
def test_bad_inputs_raise_named_errors(make: object, error: type[RecedeError], match: str) -> None:
    assert issubclass(error, RecedeError)
    with pytest.raises(error, match=match):
        make()  # type: ignore[operator]


def test_inputs_are_not_modified() -> None:
    A, B, Q, R = _A.copy(), _B.copy(), np.eye(2), np.eye(1)
    dlqr(A, B, Q, R)
    assert_allclose(A, _A)
    assert_allclose(B, _B)
    assert_allclose(Q, np.eye(2))
    assert_allclose(R, 1.0)
