"""Tests of recede.control.match_controller (inverse LQR / controller matching)."""

from __future__ import annotations

import builtins

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from numpy.testing import assert_allclose

from recede.control import ControllerMatch, dlqr, match_controller
from recede.errors import BackendNotInstalledError, DimensionError, InvalidParameterError, UnknownParameterError
from recede.mpc import LinearMPC, Weights, linear_law
from recede.systems import LinearSystem

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md

# (nx, nu) of the ten seeded random plants
SIZES = [(2, 1), (3, 1), (3, 2), (4, 1), (4, 2), (5, 2), (5, 3), (6, 1), (6, 2), (6, 3)]


def _random_lqr(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random (typically unstable) plant and the LQR gain of random weights."""
    rng = np.random.default_rng(100 + seed)
    nx, nu = SIZES[seed]
    A = rng.normal(size=(nx, nx)) * 1.3 / np.sqrt(nx)
    B = rng.normal(size=(nx, nu))
    M = rng.normal(size=(nx, nx))
    Q0 = M @ M.T + 0.1 * np.eye(nx)
    L = rng.normal(size=(nu, nu))
    R0 = L @ L.T + 0.5 * np.eye(nu)
    K, _ = dlqr(A, B, Q0, R0)
    return A, B, K


@pytest.mark.parametrize("seed", range(len(SIZES)))
def test_recovers_lqr_gain_of_random_plants(seed: int) -> None:
    A, B, K = _random_lqr(seed)
    m = match_controller(A, B, K)
    assert isinstance(m, ControllerMatch)
    assert m.exact and m.residual < 1e-7
    # an independent route: scipy's DARE for the found weights gives back K
    P = scipy.linalg.solve_discrete_are(A, B, m.Q, m.R)
    K_scipy = -np.linalg.solve(m.R + B.T @ P @ B, B.T @ P @ A)
    assert_allclose(K_scipy, K, rtol=0, atol=1e-6 * max(1.0, np.abs(K).max()))
    assert_allclose(dlqr(A, B, m.Q, m.R)[0], K, rtol=0, atol=1e-6 * max(1.0, np.abs(K).max()))
    assert_allclose(m.P, P, rtol=1e-8, atol=1e-8)
    # the weights are legal: Q PSD, R PD with the R >= I normalisation
    assert np.linalg.eigvalsh(m.Q).min() >= -1e-12
    assert np.linalg.eigvalsh(m.R).min() >= 1.0 - 1e-7
    assert np.linalg.eigvalsh(m.terminal).min() >= -1e-12


@pytest.mark.parametrize("seed", [0, 4, 9])
@pytest.mark.parametrize("horizon", [1, 5])
def test_unconstrained_mpc_with_matched_weights_is_k(seed: int, horizon: int) -> None:
    A, B, K = _random_lqr(seed)
    m = match_controller(A, B, K)
    model = LinearSystem(A, B, dt=1.0)
    tol = 1e-6 * max(1.0, np.abs(K).max())
    for weights in (Weights(x=m.Q, u=m.R, terminal=m.terminal), Weights(x=m.Q, u=m.R, terminal="lqr")):
        mpc = LinearMPC(model, horizon, weights=weights)
        assert_allclose(linear_law(mpc).Kx, K, rtol=0, atol=tol)
        x = np.random.default_rng(seed).normal(size=A.shape[0])
        assert_allclose(mpc(x), K @ x, rtol=0, atol=tol * (1 + np.abs(x).sum()))


def test_horizon_without_terminal_weight_is_not_k() -> None:
    # the finite-horizon law without P is a different gain: the matching needs the terminal weight
    A, B, K = _random_lqr(3)
    m = match_controller(A, B, K)
    mpc = LinearMPC(LinearSystem(A, B, dt=1.0), 2, weights=Weights(x=m.Q, u=m.R))
    assert np.abs(linear_law(mpc).Kx - K).max() > 1e-3


def test_fixed_r_scales_the_weights() -> None:
    A, B, K = _random_lqr(1)
    free = match_controller(A, B, K)
    fixed = match_controller(A, B, K, R=3.0 * free.R)
    assert fixed.exact
    assert_allclose(fixed.R, 3.0 * free.R)
    assert_allclose(dlqr(A, B, fixed.Q, fixed.R)[0], K, atol=1e-6)


def test_scalar_unmatchable_gain_closed_form() -> None:
    # a = 0.5, b = 1, K = +0.3 (closed loop 0.8): every LQR gain here has K <= 0, so no weights match.
    # With R >= 1 and Q >= 0 the best residual is (R + P) K + P a = 0.3 R + 0.8 P, P = 0.09 R / 0.36
    # + q / 0.36, minimised at q = 0, R = 1: residual 0.5; the LQR law of (0, 1) is K = 0.
    m = match_controller([[0.5]], [[1.0]], [[0.3]])
    assert not m.exact
    assert m.residual == pytest.approx(0.5, abs=1e-6)
    assert_allclose(m.Q, 0.0, atol=1e-7)
    assert_allclose(m.R, 1.0, atol=1e-6)
    assert_allclose(m.K_matched, 0.0, atol=1e-6)
    assert m.gain_error == pytest.approx(0.3, abs=1e-6)


def test_pole_placement_gain_is_not_an_lqr_gain() -> None:
    # a stabilising pole-placement gain with a closed-loop pole at -0.95 is no LQR optimum: the
    # residual stays large and the achieved gain is reported as different, not as matched
    A = np.array([[1.1, 0.2], [0.0, 0.9]])
    B = np.array([[0.0], [1.0]])
    K = -scipy.signal.place_poles(A, B, [0.1, -0.95]).gain_matrix
    m = match_controller(A, B, K)
    assert not m.exact
    assert m.residual > 1.0
    assert m.gain_error > 0.1
    assert_allclose(m.K_matched, dlqr(A, B, m.Q, m.R)[0])
    assert "exact=False" in repr(m)


def test_unstable_gain_raises_with_spectral_radius() -> None:
    A = np.array([[1.1, 0.2], [0.0, 0.9]])
    with pytest.raises(InvalidParameterError, match=r"K of match_controller must stabilise.*1\.1"):
        match_controller(A, [[0.0], [1.0]], [[0.0, 0.0]])


def test_bad_inputs() -> None:
    A, B = np.eye(2) * 0.5, np.ones((2, 1))
    with pytest.raises(DimensionError, match="K of match_controller"):
        match_controller(A, B, np.zeros((2, 2)))
    with pytest.raises(InvalidParameterError, match="R of match_controller"):
        match_controller(A, B, np.zeros((1, 2)), R=-1.0)
    with pytest.raises(InvalidParameterError, match="'tol'"):
        match_controller(A, B, np.zeros((1, 2)), tol=0.0)
    with pytest.raises(UnknownParameterError, match="Q"):
        match_controller(A, B, np.zeros((1, 2)), Q=np.eye(2))


def test_missing_cvxpy_raises_backend_error(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def fake_import(name: str, *args: object, **kwargs: object) -> object:
        if name == "cvxpy":
            raise ImportError("No module named 'cvxpy'")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(BackendNotInstalledError, match=r"pip install 'recede\[design\]'"):
        match_controller(np.eye(1) * 0.5, [[1.0]], [[-0.1]])
