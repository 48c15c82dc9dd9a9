"""The notes' quadcopter example: the model's physics, the constraints and the closed loop it suggests."""

import numpy as np
import pytest

import recede as rc
from recede.errors import InvalidParameterError
from recede.examples import quadcopter, quadcopter_system
from recede.examples._quadcopter import GRAVITY, X0


def test_model_is_the_notes_vector_field():
    system = quadcopter_system(dt=0.01, substeps=4)
    assert (system.nx, system.nu, system.ny) == (6, 2, 6) and system.derivatives == "casadi"
    x, u = np.array([1.0, 2.0, 0.4, 3.0, -1.0, 0.2]), np.array([1.5, -2.0])
    rates = (system.step(x, u) - x) / 0.01  # ~ the vector field (an O(dt) forward difference)
    expected = [3.0, -1.0, 0.2, (1.5 + GRAVITY) * np.sin(0.4), (1.5 + GRAVITY) * np.cos(0.4) - GRAVITY, -2.0]
    np.testing.assert_allclose(rates, expected, atol=0.1)
    np.testing.assert_allclose(system.step(np.zeros(6), np.zeros(2)), np.zeros(6), atol=1e-15)  # hover
    # the linearisation at hover: y'' = g a, z'' = u1, a'' = u2 (continuous), sampled by RK4
    A, B = quadcopter_system().jacobians(np.zeros(6), np.zeros(2))
    assert A[3, 2] == pytest.approx(GRAVITY * 0.1, rel=1e-2) and B[4, 0] == pytest.approx(0.1, rel=1e-12)
    assert system.names["x"][2] == "pitch"


def test_suggested_controller_regulates_velocities_and_pitch_within_the_notes_constraints():
    example = quadcopter("rti")
    assert isinstance(example.controller, rc.NonlinearMPC) and example.controller.mode == "rti"
    assert set(example.controllers) == {"rti", "sqp", "ltv"} and example.steps == 60
    np.testing.assert_allclose(example.x0, X0)
    result = example.simulate()
    x, u = result.x, result.u
    assert all(s is rc.Status.OPTIMAL for s in result.status)
    assert np.abs(u).max() <= 10 + 1e-7
    limits = np.array([3.0, 30.0, 10.0, 1.0])  # |a|, |y'|, |z'|, |a'|
    assert np.all(np.abs(x[:, [2, 3, 4, 5]]) <= limits + 1e-6)
    assert np.abs(x[:, 5]).max() == pytest.approx(1.0, abs=1e-6)  # the pitch-rate limit binds
    assert np.abs(x[-1, 2:]).max() < 1e-3  # velocities and pitch regulated to zero in 6 s
    assert "quadcopter-rti" in repr(example)


def test_bad_mode_raises():
    with pytest.raises(InvalidParameterError, match="mode"):
        quadcopter("ipopt")


def test_example_script_runs(tmp_path, monkeypatch):
    import json
    import runpy
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "examples" / "nonlinear_mpc.py"
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):  # the script pins threads; keep that local
        monkeypatch.setenv(name, "1")
    monkeypatch.setattr(sys, "argv", [str(script), "--out", str(tmp_path), "--steps", "4", "--repeats", "1"])
    runpy.run_path(str(script), run_name="__main__")
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert all((tmp_path / name).exists() for name in ("closed_loop.png", "drag_plant.png", "rti_kkt.png"))
    assert summary["ipopt"]["max_abs_U_difference"] < 1e-5 and summary["ipopt"]["relative_cost_difference"] < 1e-8
    assert set(summary["nominal"]) == {"sqp", "rti", "ltv"}
