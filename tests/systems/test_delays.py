"""Tests of recede.systems._delays through LinearSystem.from_continuous(..., input_delay=, output_delay=).

The reference is an independent fine-grid simulation of the continuous delayed plant: exact steps of
``dx/dt = A x + B u`` over dt/1000 with the delayed piecewise-constant input (every switching instant lies on the
grid), outputs read at ``k dt - output_delay``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_allclose, assert_array_equal

from recede.errors import DimensionError, InvalidParameterError
from recede.systems import LinearSystem

_SUB = 1000  # fine steps per sample


def _fine_grid(A, B, C, D, Bv, Dv, dt, tau_u, tau_y, U, V):
    """y[k] of the continuous plant with delays tau_u (per input) and tau_y (per output), from rest."""
    nx, nu, nv = A.shape[0], B.shape[1], Bv.shape[1]
    h = dt / _SUB
    E = scipy.linalg.expm(np.block([[A, B, Bv], [np.zeros((nu + nv, nx + nu + nv))]]) * h)
    Ph, Gh = E[:nx, :nx], E[:nx, nx:]

    def inputs(t):  # u(t - tau_u) and v(t), zero before time 0 (ZOH, right-continuous)
        k = np.floor((t - np.asarray(tau_u)) / dt + 1e-9).astype(int)
        u = np.array([U[i, j] if i >= 0 else 0.0 for j, i in enumerate(k)])
        return u, V[int(np.floor(t / dt + 1e-9))]

    steps = len(U) * _SUB
    states = [np.zeros(nx)]
    for m in range(steps):
        u, v = inputs((m + 0.5) * h)  # constant over the fine step: its midpoint is off every switch
        states.append(Ph @ states[-1] + Gh @ np.concatenate([u, v]))
    Y = np.zeros((len(U), C.shape[0]))
    for k in range(len(U)):
        for i in range(C.shape[0]):
            t = k * dt - tau_y[i]
            if t < -1e-12:
                continue  # the plant was at rest
            m = int(round(t / h))
            u, v = inputs(m * h)
            Y[k, i] = C[i] @ states[m] + D[i] @ u + Dv[i] @ v
    return Y


def _sampled(system: LinearSystem, U, V):
    x, Y = np.zeros(system.nx), []
    for u, v in zip(U, V):
        Y.append(system.output(x, u, v))
        x = system.step(x, u, v=v)
    return np.array(Y)


def _plant(seed: int, nx: int = 3, nu: int = 2, ny: int = 2, nv: int = 1):
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(nx, nx)), rng.normal(size=(nx, nu)), rng.normal(size=(ny, nx)), rng.normal(size=(ny, nu)),
            rng.normal(size=(nx, nv)), rng.normal(size=(ny, nv)))


@pytest.mark.parametrize(("tau_u", "tau_y"), [
    (0.13, 0.0),  # the issue's case: 2.6 samples at dt = 0.05
    ([0.13, 0.02], [0.07, 0.0]),  # per signal; fractions above and below the output's
    ([0.0, 0.1], [0.1, 0.03]),  # a whole-sample input and output delay beside fractional ones
    (0.03, 0.02),  # input fraction above the output fraction (the intersample state splits the input)
    (0.02, 0.03),
])
def test_sampled_model_equals_the_fine_grid_simulation(tau_u, tau_y) -> None:
    dt, steps = 0.05, 14
    A, B, C, D, Bv, Dv = _plant(0)
    rng = np.random.default_rng(1)
    U, V = rng.normal(size=(steps, 2)), rng.normal(size=(steps, 1))
    system = LinearSystem.from_continuous(A, B, C, D, dt=dt, Bv=Bv, Dv=Dv, input_delay=tau_u, output_delay=tau_y)
    tau_u_, tau_y_ = np.broadcast_to(tau_u, (2,)), np.broadcast_to(tau_y, (2,))
    reference = _fine_grid(A, B, C, D, Bv, Dv, dt, tau_u_, tau_y_, U, V)
    assert np.abs(reference).max() > 0.1  # the comparison is not of zeros
    # the fine grid is exact up to round-off (~1e-13 measured); 1e-9 as asked, with that margin
    assert_allclose(_sampled(system, U, V), reference, rtol=0.0, atol=1e-9)


def test_the_issue_case_states_and_names() -> None:
    A, B, C = [[0.0, 1.0], [-2.0, -0.3]], [[0.0], [1.0]], [[1.0, 0.0]]
    system = LinearSystem.from_continuous(A, B, C, dt=0.05, input_delay=0.13, names={"u": ["F"], "y": ["p"]})
    # 0.13 s = 2 samples + 0.03 s: u(t-3) acts for 0.03 s of each sample, u(t-2) for 0.02 s
    assert system.names["x"] == ("x1", "x2", "F(t-3)", "F(t-2)", "F(t-1)")
    plain = LinearSystem.from_continuous(A, B, C, dt=0.05)
    assert_allclose(system.A[:2, :2], plain.A)
    gamma0 = LinearSystem.from_continuous(A, B, C, dt=0.02).B  # int_0^{dt-f} expm(A s) ds B
    gamma1 = scipy.linalg.expm(np.array(A) * 0.02) @ LinearSystem.from_continuous(A, B, C, dt=0.03).B
    assert_allclose(system.A[:2, 2:3], gamma1, rtol=1e-12)
    assert_allclose(system.A[:2, 3:4], gamma0, rtol=1e-12)
    assert_allclose(gamma0 + gamma1, plain.B, rtol=1e-12)  # a constant input sees the plain ZOH gain


@pytest.mark.parametrize("steps", [1, 3])
def test_whole_sample_input_delay_equals_with_input_delay(steps: int) -> None:
    A, B, C, D, Bv, Dv = _plant(2)
    dt = 0.1
    delayed = LinearSystem.from_continuous(A, B, C, D, dt=dt, Bv=Bv, Dv=Dv, input_delay=steps * dt)
    reference = LinearSystem.from_continuous(A, B, C, D, dt=dt, Bv=Bv, Dv=Dv).with_input_delay(steps)
    for name in ("A", "B", "C", "D", "Bv", "Dv"):
        assert_allclose(getattr(delayed, name), getattr(reference, name), rtol=1e-12, atol=1e-15)
    assert delayed.names == reference.names


def test_zero_delays_equal_the_plain_discretisation() -> None:
    A, B, C, D, Bv, Dv = _plant(3)
    delayed = LinearSystem.from_continuous(A, B, C, D, dt=0.1, Bv=Bv, Dv=Dv, input_delay=0.0, output_delay=[0, 0])
    plain = LinearSystem.from_continuous(A, B, C, D, dt=0.1, Bv=Bv, Dv=Dv)
    for name in ("A", "B", "C", "D", "Bv", "Dv"):
        assert_allclose(getattr(delayed, name), getattr(plain, name), rtol=1e-12, atol=1e-15)
    assert delayed.names == plain.names


def test_output_delay_queue_names_and_sizes() -> None:
    A, B, C, D, Bv, Dv = _plant(4)
    system = LinearSystem.from_continuous(A, B, C, D, dt=0.05, output_delay=[0.07, 0.1])
    # y1: 1.4 samples -> the undelayed y1 at 1.4 and 0.4 samples ago; y2: 2 samples -> at 2 and 1 ago;
    # ordered by queue position (oldest first), then by output, as the input queue
    assert system.names["x"][3:] == ("y1(t-1.4)", "y2(t-2)", "y1(t-0.4)", "y2(t-1)")
    assert system.nx == 7
    assert_array_equal(system.D, 0.0)  # the feedthrough now acts through the queue


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"input_delay": -0.1}, InvalidParameterError, "'input_delay' parameter of LinearSystem.from_continuous .*>= 0"),
    ({"output_delay": [0.1, 0.2, 0.3]}, DimensionError, "output_delay of .* must have ny=2 entries"),
    ({"input_delay": np.nan}, InvalidParameterError, "input_delay of .*NaN"),
])
def test_bad_delays_are_refused(kwargs, error, message: str) -> None:
    A, B, C, D, _, _ = _plant(5)
    with pytest.raises(error, match=message):
        LinearSystem.from_continuous(A, B, C, D, dt=0.1, **kwargs)


def test_with_input_delay_points_to_from_continuous_for_seconds() -> None:
    system = LinearSystem([[0.9]], [[1.0]], dt=0.1)
    with pytest.raises(InvalidParameterError, match=r"'steps' parameter .*int >= 0.*got 0\.3.*"
                                                     r"from_continuous\(\.\.\., dt=dt, input_delay=seconds\)"):
        system.with_input_delay(0.3)
