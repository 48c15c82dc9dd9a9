"""The DC-TMPC examples: the bioreactor with set-membership learning, and the quadcopter's DC model."""

import numpy as np
import pytest

import recede as rc


@pytest.fixture(scope="module")
def example():
    return rc.examples.bioreactor(steps=6, horizon=4)


def test_network_model_is_dc_and_its_error_is_covered_by_w(example):
    net = example.network
    assert all(np.all(T >= 0) for T in net.Theta[:-1])
    w = np.asarray(example.disturbance.support(np.eye(4)))
    assert np.all(w >= example.fit_error) and w[0] < 0.02   # W covers the measured model error, and is small


def test_closed_loop_is_feasible_inside_the_tube_and_learns_theta(example):
    run = example.run()
    assert all(s is rc.Status.OPTIMAL for s in run.statuses) and len(run.statuses) == 6
    assert all(run.inside) and run.violations == 0
    theta = example.plant.theta
    first, last = run.parameter_boxes[0], run.parameter_boxes[-1]
    assert np.all(last[0] <= theta + 1e-9) and np.all(theta <= last[1] + 1e-9)   # the true parameter stays in
    assert np.all(last[1] - last[0] <= first[1] - first[0] + 1e-12)             # the set never grows
    assert np.prod(last[1] - last[0]) < 0.9 * np.prod(first[1] - first[0])      # and it does shrink
    assert run.x[-1, 2] > run.x[0, 2]                                            # product is formed


def test_quadcopter_dc_model_and_first_moves():
    ex = rc.examples.quadcopter_dc(horizon=5, samples=200)
    assert ex.polynomial.margin.min() > 0
    z = np.array([0.2, 1.0, -0.5, 0.1, 1.0, 0.5])
    assert np.abs(ex.plant.step(z[:4], z[4:]) - ex.model.step(z[:4], z[4:])).max() <= ex.fit_error.max() * 1.5
    ctrl = ex.controller
    x = np.array([0.05, 1.0, -0.5, 0.0])
    for _ in range(2):
        res = ctrl.solve_tube(x)
        # a convexified problem whose cutting planes Clarabel could not finish is INACCURATE; the tube itself
        # comes from the exact forward pass, checked by contains() below
        assert res.solution.ok and all(s in (rc.Status.OPTIMAL, rc.Status.INACCURATE) for s in res.statuses)
        x = ex.plant.step(x, res.solution.u)
        assert res.contains(1, x, tol=1e-7)
        assert np.all(np.abs(res.solution.u) <= 10 + 1e-9)
