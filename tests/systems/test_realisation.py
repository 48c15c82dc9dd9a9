"""Tests of recede.systems._realisation: minimal realisations of transfer matrices (orders, responses)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from recede.errors import InvalidParameterError
from recede.systems._realisation import minimal_realisation, reachable_part, transfer_matrix_realisation

control = pytest.importorskip("control")

# (transfer matrix as (num, den), McMillan degree known by hand)
_KNOWN = {
    "equal entries, rank 1": (([[[1], [1]], [[1], [1]]], [[[1, 1], [1, 1]], [[1, 1], [1, 1]]]), 1),
    "diagonal, repeated pole": (([[[1], [0]], [[0], [1]]], [[[1, 1], [1]], [[1], [1, 1]]]), 2),
    "SISO with a cancellation": (([[[1, 1]]], [[[1, 3, 2]]]), 1),
    "column sharing a pole": (([[[1]], [[2]]], [[[1, 1]], [[1, 1]]]), 1),
    "row sharing a pole": (([[[1], [2]]], [[[1, 1], [1, 1]]]), 1),
    # [[1/(s+1), (s+2)/((s+1)(s+2))], [(2s+1)/(s+2), 3/(s+4)]]: poles -1 (rank-1 row), -2, -4
    "2x2 with a cancelled entry": (([[[1], [1, 2]], [[2, 1], [3]]], [[[1, 1], [1, 3, 2]], [[1, 2], [1, 4]]]), 3),
    "double pole, biproper": (([[[1, 0, 0], [1]]], [[[1, 2, 1], [1, 1]]]), 2),
}


def _response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, s: complex) -> np.ndarray:
    return C @ np.linalg.solve(s * np.eye(A.shape[0]) - A, B) + D


def _check_response(G, A, B, C, D, points) -> None:
    """The realisation's response equals python-control's evaluation of the transfer matrix."""
    for s in points:
        reference = np.atleast_2d(G(s))
        assert_allclose(_response(A, B, C, D, s), reference, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(reference).max()))


@pytest.mark.parametrize("case", list(_KNOWN), ids=list(_KNOWN))
def test_known_mcmillan_degrees_and_responses(case: str) -> None:
    (num, den), degree = _KNOWN[case]
    G = control.tf(num, den)
    A, B, C, D = transfer_matrix_realisation(G.num, G.den, "test")
    assert A.shape == (degree, degree) and B.shape == (degree, G.ninputs) and C.shape == (G.noutputs, degree)
    _check_response(G, A, B, C, D, 1j * np.logspace(-2, 2, 25))


@pytest.mark.parametrize(("nx", "nu", "ny", "seed"), [(4, 2, 3, 0), (5, 3, 2, 1), (6, 2, 2, 2)])
def test_transfer_matrix_of_a_minimal_system_is_realised_at_its_order(nx: int, nu: int, ny: int, seed: int) -> None:
    # python-control's tf of a random (hence minimal) system has per-column common denominators: each
    # entry has degree nx, nu*ny*nx states before reduction; the McMillan degree is nx
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nx, nx))
    A -= (np.abs(np.linalg.eigvals(A)).max() + 0.5) * np.eye(nx)
    sys = control.ss(A, rng.normal(size=(nx, nu)), rng.normal(size=(ny, nx)), rng.normal(size=(ny, nu)))
    G = control.tf(sys)
    Ar, Br, Cr, Dr = transfer_matrix_realisation(G.num, G.den, "test")
    assert Ar.shape == (nx, nx)
    assert_allclose(np.sort_complex(np.linalg.eigvals(Ar)), np.sort_complex(np.linalg.eigvals(A)), rtol=1e-7)
    _check_response(G, Ar, Br, Cr, Dr, 1j * np.logspace(-2, 2, 25))


def test_discrete_transfer_matrix_markov_parameters() -> None:
    G = control.tf([[[1, 0.2], [1]], [[0.5], [1, -0.1]]], [[[1, -0.5], [1, -0.8, 0.1]], [[1, 0.3], [1, -0.2]]], 0.1)
    A, B, C, D = transfer_matrix_realisation(G.num, G.den, "test")
    assert A.shape == (5, 5)  # no shared poles: 1 + 2 + 1 + 1
    _check_response(G, A, B, C, D, np.exp(1j * np.linspace(0.01, np.pi, 20)))
    # impulse response (Markov parameters D, CB, CAB, ...) against python-control's, entry by entry
    T = np.arange(12) * 0.1
    for j in range(2):
        for i in range(2):
            reference = control.impulse_response(G[i, j], T).outputs * 0.1  # its discrete impulse has area 1
            ours = [D[i, j]] + [(C @ np.linalg.matrix_power(A, k) @ B)[i, j] for k in range(11)]
            assert_allclose(ours, reference, rtol=1e-9, atol=1e-12)


def test_static_and_zero_entries_need_no_states() -> None:
    A, B, C, D = transfer_matrix_realisation([[[2.0], [0.0]], [[1.0], [1.0]]], [[[4.0], [1.0]], [[1.0, 1.0], [1.0]]],
                                             "test")
    assert A.shape == (1, 1)
    assert_allclose(D, [[0.5, 0.0], [0.0, 1.0]])


def test_reachable_part_of_an_uncontrollable_pair() -> None:
    A = np.diag([0.5, 0.9, -0.3])
    B = np.array([[1.0], [0.0], [1.0]])
    Z, r = reachable_part(A, B)
    assert r == 2
    assert_allclose(Z.T @ Z, np.eye(3), atol=1e-14)
    At = Z.T @ A @ Z
    assert_allclose(At[r:, :r], 0.0, atol=1e-14)
    assert_allclose((Z.T @ B)[r:], 0.0, atol=1e-14)
    Am, _, _ = minimal_realisation(A, B, np.ones((1, 3)))
    assert_allclose(np.sort(np.linalg.eigvals(Am).real), [-0.3, 0.5])


@pytest.mark.parametrize(("num", "den", "message"), [
    ([[[1, 0, 0]]], [[[1, 1]]], r"improper in entry \(output 0, input 0\): numerator degree 2 > denominator degree 1"),
    ([[[1]]], [[[0, 0]]], "zero denominator"),
    ([[[1, np.nan]]], [[[1, 1]]], "malformed numerator of entry"),
])
def test_bad_entries_are_refused(num, den, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        transfer_matrix_realisation(num, den, "owner")
