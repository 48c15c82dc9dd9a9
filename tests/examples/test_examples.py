"""Every bundled example runs, and shows the physics the notes describe."""

import numpy as np
import pytest

import recede as rc
from recede.errors import InvalidParameterError
from recede.examples import (EXAMPLES, Example, afti16, dc_servo, double_integrator, tracking)
from recede.sim import SimulationResult

VARIANTS = [
    (double_integrator, "notes"), (double_integrator, "state_constraint"), (double_integrator, "lqr"),
    (tracking, "unconstrained"), (tracking, "amplitude"), (tracking, "slew"),
    (afti16, "constrained"), (afti16, "wy100"), (afti16, "attack_limit"), (afti16, "saturated"),
    (dc_servo, "step"), (dc_servo, "sine"),
]
TORQUE_LIMIT = 78.5398


@pytest.fixture(scope="module")
def runs():
    """Each variant's Example and run() output, computed once."""
    return {(f.__name__, v): (f(v), f(v).run()) for f, v in VARIANTS}


def single(runs, name, variant):
    example, result = runs[(name, variant)]
    assert isinstance(result, SimulationResult)
    return example, result


@pytest.mark.parametrize("function, variant", VARIANTS, ids=lambda p: getattr(p, "__name__", p))
def test_every_example_runs(runs, function, variant):
    example, result = runs[(function.__name__, variant)]
    assert isinstance(example, Example) and example.name in repr(example)
    results = result if isinstance(result, dict) else {example.label: result}
    assert list(results)[0] == example.label
    for res in results.values():
        assert res.steps == example.steps
        assert all(s is rc.Status.OPTIMAL for s in res.status)
        res.metrics()
    with pytest.raises(AttributeError):
        example.steps = 3


def test_registry_and_bad_variant():
    assert set(EXAMPLES) == {"double_integrator", "tracking", "afti16", "dc_servo", "quadcopter", "planar_drone",
                             "bioreactor", "pwa_rotation", "chance_constrained"}
    with pytest.raises(InvalidParameterError, match="variant"):
        afti16("unstable")
    with pytest.raises(InvalidParameterError, match="reference"):
        dc_servo("ramp")
    with pytest.raises(KeyError, match="nope"):
        afti16().simulate("nope")


def test_double_integrator_matches_the_notes_qp():
    mpc = double_integrator().controller
    np.testing.assert_allclose(mpc.qp.H, [[4.2, 2.0], [2.0, 2.2]], atol=1e-12)


def test_double_integrator_physics(runs):
    for variant in ("notes", "state_constraint", "lqr"):
        _, res = single(runs, "double_integrator", variant)
        assert np.max(np.abs(res.u)) <= 1 + 1e-9
        assert np.linalg.norm(res.x[-1]) < 1e-6  # regulated to the origin
    _, free = single(runs, "double_integrator", "notes")
    _, limited = single(runs, "double_integrator", "state_constraint")
    assert free.x[:, 1].min() < -2.5  # without the limit the velocity reaches -3
    assert limited.x[:, 1].min() >= -1 - 1e-9
    lqr = double_integrator("lqr").controller
    Pdare = lqr.P + lqr.model.C.T @ lqr.Qy @ lqr.model.C
    np.testing.assert_allclose(Pdare, [[2.1429, 1.2246], [1.2246, 1.3996]], atol=1e-4)


def test_tracking_physics(runs):
    for variant in ("unconstrained", "amplitude", "slew"):
        _, res = single(runs, "tracking", variant)
        assert abs(res.y[-1, 0] - 1.0) < 1e-3
    _, amplitude = single(runs, "tracking", "amplitude")
    assert amplitude.u.min() >= 0.8 - 1e-9 and amplitude.u.max() <= 1.2 + 1e-9
    assert amplitude.u.max() == pytest.approx(1.2)  # the limit is active
    _, slew = single(runs, "tracking", "slew")
    du = np.diff(np.r_[0.0, slew.u[:, 0]])
    assert np.max(np.abs(du)) <= 0.2 + 1e-9
    _, free = single(runs, "tracking", "unconstrained")
    assert np.max(np.abs(np.diff(np.r_[0.0, free.u[:, 0]]))) > 0.2  # the limit matters


def test_afti16_constrained_tracks_and_saturated_diverges(runs):
    example, results = runs[("afti16", "constrained")]
    assert list(results) == ["constrained", "saturated"]
    good, bad = results["constrained"], results["saturated"]
    assert abs(good.y[-1, 1] - 10.0) <= 0.1          # pitch within 1 % of 10 deg
    assert abs(good.y[-1, 0]) <= 0.1                 # attack back to 0
    assert np.max(np.abs(good.u)) <= 25 + 1e-9
    assert np.max(np.abs(bad.u)) <= 25 + 1e-9        # the actuator saturates ...
    assert np.max(np.abs(bad.u_commanded)) > 25       # ... what the linear law asks for
    assert np.max(np.abs(bad.y)) > 100                # and the loop diverges
    assert abs(bad.y[-1, 1]) > abs(bad.y[example.steps // 2, 1])


def test_afti16_variants(runs):
    _, wy100 = single(runs, "afti16", "wy100")
    _, base = runs[("afti16", "constrained")]
    assert abs(wy100.y[-1, 1] - 10.0) <= 0.1
    assert np.max(np.abs(wy100.y[:, 0])) < np.max(np.abs(base["constrained"].y[:, 0]))
    _, limited = single(runs, "afti16", "attack_limit")
    assert np.max(np.abs(limited.y[:, 0])) < 0.7     # soft |attack| <= 0.5, rho = 1e5
    assert abs(limited.y[-1, 1] - 10.0) <= 0.1
    _, saturated = single(runs, "afti16", "saturated")
    assert np.max(np.abs(saturated.y)) > 100


def test_dc_servo_physics(runs):
    _, step = single(runs, "dc_servo", "step")
    assert np.max(np.abs(step.y[:, 1])) <= TORQUE_LIMIT + 1e-6
    assert np.max(np.abs(step.u)) <= 220 + 1e-9
    assert abs(step.y[-1, 0] - np.pi / 2) < 1e-3 * np.pi / 2   # 90 deg reached
    assert np.max(np.abs(step.y[:, 1])) > 0.99 * TORQUE_LIMIT  # the torque limit is active
    _, sine = single(runs, "dc_servo", "sine")
    assert np.max(np.abs(sine.y[:, 1])) <= TORQUE_LIMIT + 1e-6
    assert np.max(np.abs(sine.u)) <= 220 + 1e-9
    np.testing.assert_allclose(sine.r[:, 0], np.pi * np.sin(0.4 * sine.t))
    assert np.max(sine.y[:, 0]) > 0.9 * np.pi                  # follows the sine's amplitude


def test_plant_matrices_follow_the_notes():
    from recede.examples import dc_servo_plant, tracking_plant

    servo = dc_servo_plant()
    assert servo.names["y"] == ("theta_L", "T") and servo.dt == 0.1
    # DC gains: the torque output reads k_theta (theta_M / rho - theta_L)
    np.testing.assert_allclose(servo.C[1], [-1280.2, 0.0, 64.01, 0.0])
    G = tracking_plant()
    dc_gain = (G.C @ np.linalg.solve(np.eye(2) - G.A, G.B))[0, 0]
    assert dc_gain == pytest.approx(1.0)
    assert np.sort(np.abs(np.linalg.eigvals(G.A))) == pytest.approx(np.exp(-0.2 * 0.5) * np.ones(2))


def test_pwa_rotation_solvers_agree_and_switch_modes():
    from recede.examples import pwa_rotation

    runs = pwa_rotation(steps=10).run()
    np.testing.assert_allclose(runs["bnb"].u, runs["miqp"].u, atol=1e-4)  # the same MIQP, two solvers
    assert np.abs(runs["miqp"].x[-1]).max() < 0.05 and np.abs(runs["milp"].x[-1]).max() < 0.05
    signs = {bool(x[0] >= 0) for x in runs["miqp"].x}
    assert signs == {True, False}  # the loop visits both modes
    assert np.abs(runs["milp"].u).max() <= 1.0 + 1e-9


def test_chance_constrained_example_shares_one_noise_sequence_and_tightens():
    from recede.examples import chance_constrained, chance_constrained_controllers

    ex = chance_constrained(steps=6, seed=4)
    assert list(ex.controllers) == ["indirect", "reset", "scenario", "nominal"]
    assert ex.w.shape == (6, 2) and np.array_equal(ex.w, chance_constrained(steps=6, seed=4).w)
    _, noise, controllers = chance_constrained_controllers()
    assert np.all(controllers["indirect"].tightening["x"][1:, 1] > 0)  # the speed bound is tightened
    runs = ex.run()
    np.testing.assert_allclose(runs["indirect"].x[1] - runs["nominal"].x[1],
                               ex.plant.B @ (runs["indirect"].u[0] - runs["nominal"].u[0]), atol=1e-12)
