"""The planar drone on a windy day: the model, the matched/unmatched split and the closed-loop comparison."""

import numpy as np
import pytest
import scipy.integrate

import recede as rc
from recede.examples._planar_drone import PARAMETERS, _discretise


@pytest.fixture(scope="module")
def drone():
    return rc.examples.planar_drone()


def test_discretisation_against_an_ode_solver():
    """One step of the ZOH model equals integrating the linearised ODE with u and f held."""
    A, B, E = _discretise()
    m, l, J, g, dt = (PARAMETERS[k] for k in ("mass", "arm", "inertia", "gravity", "dt"))
    rng = np.random.default_rng(0)
    x0, u, f = rng.normal(size=6), rng.normal(size=2), rng.normal(size=2)

    def rhs(t, x):
        return [x[3], x[4], x[5], -g * x[2] + f[0], (u[0] + u[1]) / m + f[1], l * (u[0] - u[1]) / J]

    out = scipy.integrate.solve_ivp(rhs, (0.0, dt), x0, rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(A @ x0 + B @ u + E @ f, out, atol=1e-8)


def test_vertical_drag_is_matched_horizontal_is_not(drone):
    ctrl = drone.controllers["adaptive"]
    _, _, E = _discretise()
    residual = (np.eye(6) - ctrl.matched) @ E
    np.testing.assert_allclose(residual[:, 1], 0.0, atol=1e-12)         # f_z: exactly in range(B)
    assert np.linalg.norm(residual[:, 0]) > 0.5 * np.linalg.norm(E[:, 0])  # f_x: mostly unmatched
    # the features reproduce the drag model g(x) = E (k/m) (V - v)
    a = drone.true_parameters(3.0, 22.5)
    x = np.array([0.1, -0.2, 0.05, 0.3, -0.4, 0.1])
    k_m = PARAMETERS["drag"] / PARAMETERS["mass"]
    wind = 3.0 * np.array([np.sin(np.deg2rad(22.5)), -np.cos(np.deg2rad(22.5))])
    np.testing.assert_allclose(drone.features(x) @ a, E @ (k_m * (wind - x[3:5])), atol=1e-14)
    assert drone.parameter_set.contains(a)


@pytest.mark.parametrize("angle", [0.0, 22.5])
def test_adaptive_robust_mpc_does_not_drift(drone, angle):
    """ARMPC learns the wind and hovers at the origin; tube MPC drifts by its tube's offset."""
    runs = {name: drone.simulate(name, angle=angle, steps=40, noise="vertex", seed=1)
            for name in ("adaptive", "learned", "tube")}
    drift = {name: np.abs(sim.x[-10:, :2]).mean(axis=0) for name, sim in runs.items()}
    x_max = np.array([2.0, 2.0, 0.5, 1.0, 1.0, 3.0])
    for sim in runs.values():
        assert all(s is rc.Status.OPTIMAL for s in sim.status)  # no fallback needed
        assert np.all(np.abs(sim.x) <= x_max + 1e-9) and np.all(np.abs(sim.u) <= 3.0 + 1e-9)
    assert drift["tube"][1] > 0.03                              # the wind pushes the tube MPC down
    assert drift["adaptive"][1] < 0.1 * drift["tube"][1]
    assert drift["learned"][1] < 0.5 * drift["tube"][1]         # the learned cost alone halves the sag
    if angle:
        assert drift["tube"][0] > 0.02 and drift["adaptive"][0] < 0.2 * drift["tube"][0]


def test_learned_set_contains_the_wind(drone):
    """Along a closed loop the set-membership set keeps the true parameters and the D scales never grow."""
    ctrl = drone.controllers["adaptive"].replace()
    a = drone.true_parameters(3.0, 22.5)
    rng = np.random.default_rng(4)
    lo, hi = np.asarray(drone.noise.lo), np.asarray(drone.noise.hi)
    x, sigma = np.array(drone.x0), np.ones(3)
    A, B = drone.plant.A, drone.plant.B
    for _ in range(15):
        u = ctrl(x)
        assert ctrl.estimator_state.parameter_set.contains(a, tol=1e-9)
        assert np.all(ctrl.scales <= sigma + 1e-15)
        sigma = ctrl.scales
        x = A @ x + B @ u + drone.features(x) @ a + np.where(rng.integers(0, 2, 6) == 1, hi, lo)
    assert sigma[:2].max() < 0.2  # the wind components are pinned down


def test_script_writes_the_figures(tmp_path, monkeypatch, capsys):
    import json
    import runpy
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "examples" / "adaptive_drone.py"
    monkeypatch.setattr(sys, "argv", [str(script), "--out", str(tmp_path), "--steps", "5"])
    runpy.run_path(str(script), run_name="__main__")
    for name in ("drone_trajectories.png", "drone_positions.png", "drone_learning.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["runs"]) == {f"{name}@{angle}deg" for name in ("adaptive", "learned", "tube") for angle in ("0", "22.5")}
    assert "median wall time per step" in capsys.readouterr().out
