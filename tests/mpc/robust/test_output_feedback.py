"""OutputFeedbackTubeMPC: the error sets, the observer, the guarantees under every disturbance and noise vertex."""

from __future__ import annotations

import numpy as np
import pytest

import recede as rc
from recede.errors import InvalidParameterError

pytestmark = pytest.mark.numerics  # also run under other BLAS kernels and SIMD paths: see docs/testing.md


def _design(**changes: object) -> rc.OutputFeedbackTubeMPC:
    plant = rc.LinearSystem([[1, 1], [0, 1]], [[1], [0.5]], C=[[1, 0]], dt=1.0)
    args: dict[str, object] = dict(model=plant, disturbance=rc.Box([-0.01, -0.01], [0.01, 0.01]),
                                   noise=rc.Box([-0.01], [0.01]), horizon=10,
                                   weights=rc.Weights(x=[1, 1], u=[10], terminal="lqr"),
                                   constraints=rc.Constraints(u=(-1, 1), x=(-5, 5)))
    args.update(changes)
    return rc.OutputFeedbackTubeMPC(**args)  # type: ignore[arg-type]


def test_certificate_and_error_sets() -> None:
    ctrl = _design()
    cert = ctrl.certificate()
    assert cert.ok, cert
    s = ctrl.tightened
    # the state tightening is by S_e + S_c: its support adds
    d = np.array([1.0, 0.0])
    assert float(s["x"].support(d)) <= 5 - float(s["estimation_error"].support(d)) - float(
        s["control_error"].support(d)) + 1e-9


def test_closed_loop_under_vertex_disturbances_and_noise() -> None:
    ctrl = _design()
    plant = ctrl.model
    A, B, C = plant.A, plant.B, plant.C
    S_e, S_c = ctrl.estimation_error_set, ctrl.control_error_set
    VW, VV = ctrl.disturbance.vertices(), ctrl.noise.vertices()
    rng = np.random.default_rng(11)
    for run in range(20):
        loop = ctrl.replace(x_hat0=np.array([-3.0, 0.5]))
        x = np.array([-3.0, 0.5]) + S_e.vertices()[rng.integers(len(S_e.vertices()))] * 0.99  # x(0) - xhat(0) in S_e
        for t in range(30):
            y = C @ x + VV[rng.integers(len(VV))]
            sol = loop.solve(y)
            assert sol.ok, (run, t)
            x_hat = loop.estimate
            assert S_e.contains(x - x_hat, tol=1e-7)          # estimation error stays in S_e
            assert S_c.contains(x_hat - sol.X[0], tol=1e-7)    # control error in S_c
            assert np.all(np.abs(x) <= 5 + 1e-9) and abs(sol.u[0]) <= 1 + 1e-9
            x = A @ x + B @ sol.u + VW[rng.integers(len(VW))]


def test_simulate_feeds_measurements() -> None:
    ctrl = _design(x_hat0=[-3.0, 0.5])
    sim = rc.simulate(ctrl.model, ctrl, [-3.0, 0.5], steps=40)
    assert np.abs(sim.x[-1]).max() < 0.05


def test_observer_gain_checked() -> None:
    with pytest.raises(InvalidParameterError, match="'L'.*A - L C"):
        _design(L=[[0.0], [0.0]])


def test_flat_noise_image_is_handled() -> None:
    """L V and L C S_e are lines in the plane: the control-error set is still full-dimensional and invariant."""
    ctrl = _design(noise=rc.Box([-0.05], [0.05]))
    assert ctrl.certificate().ok
    assert ctrl.control_error_set.volume() > 0
