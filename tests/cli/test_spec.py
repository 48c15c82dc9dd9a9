"""Spec reading: every key checked, errors naming the key path, plants and controllers built."""

import copy
import tomllib

import numpy as np
import pytest

from recede.cli import build_spec, bundled_specs, run_spec
from recede.errors import SpecError
from support.cli_specs import AFTI, BASE


def mutate(path, value):
    """A copy of BASE with the dotted key set (value None deletes it)."""
    data = copy.deepcopy(tomllib.loads(BASE))
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node.setdefault(key, {})
    if value is None:
        node.pop(last)
    else:
        node[last] = value
    return data


BAD = [
    ("simulaton", {"steps": 3}, "simulaton", "Did you mean 'simulation'"),
    ("controller.wieghts", {"y": 1}, "controller.wieghts", "Did you mean 'weights'"),
    ("controller.weights.y", [1, 2, 3], "controller.weights.y", "ny=1"),
    ("controller.weights.du", "big", "controller.weights.du", "a number"),
    ("controller.weights.terminal", "lqrr", "controller.weights.terminal", "lqr"),
    ("controller.weights.u", -1.0, "controller", "Weights.u"),
    ("controller.horizon", "ten", "controller.horizon", "an integer >= 1"),
    ("controller.horizon", None, "controller.horizon", "missing"),
    ("controller.control_horizon", 9, "controller", "control_horizon"),
    ("controller.type", "LinearMPCC", "controller.type", "Did you mean 'LinearMPC'"),
    ("controller.solver", "daqpp", "controller.solver", "Did you mean 'daqp'"),
    ("controller.norm", "inf", "controller.norm", "only a LPMPC"),
    ("controller.constraints.u", [1], "controller.constraints.u", "pair"),
    ("controller.constraints.u", [2, -2], "controller.constraints.u", "lo <= hi"),
    ("controller.constraints.u", [[0, 0], 1], "controller.constraints.u[0]", "nu=1"),
    ("controller.constraints.z", [0, 1], "controller.constraints.z", "unknown key"),
    ("controller.soft", {"y": 1e5}, "controller.soft.y", "not given"),
    ("controller.actuator_limits", "big", "controller.actuator_limits", "number"),
    ("plant.den", None, "plant.den", "missing"),
    ("plant.A", [[1, 0], [0, 1]], "plant", "exactly one"),
    ("plant.dt", -1.0, "plant", "dt"),
    ("plant.names", {"y": ["a", "b"]}, "plant.names.y", "ny=1"),
    ("plant", None, "plant", "missing"),
    ("simulation.steps", 0, "simulation.steps", "an integer >= 1"),
    ("simulation.x0", [0, 0, 0], "simulation.x0", "nx=2"),
    ("simulation.r", [0, 1], "simulation.r", "ny=1"),
    ("simulation.r", {"kind": "ramp"}, "simulation.r.kind", "'sine'"),
    ("simulation.r", {"kind": "sine", "amplitude": 1}, "simulation.r.omega", "missing"),
    ("simulation.preview", "yes", "simulation.preview", "true or false"),
    ("controllers", {"mpc": {"horizon": 3}}, "controllers.mpc", "already used"),
    ("controllers", {"other": {"horizon": 3, "name": "x"}}, "controllers.other.name", "not allowed"),
    ("controller.disturbance", "output", "controller.disturbance", "only a OffsetFreeMPC"),
    ("controller.integral_weight", 1.0, "controller.integral_weight", "only a IntegralMPC"),
    ("controller.measured", [0], "controller.measured", "only a OffsetFreeMPC or IntegralMPC"),
    ("simulation.mismatch", {"input_gain": [1, 2]}, "simulation.mismatch.input_gain", "nu=1"),
    ("simulation.mismatch", {"gain": 1.2}, "simulation.mismatch.gain", "unknown key"),
    ("simulation.mismatch", {}, "simulation.mismatch.input_gain", "missing"),
    ("simulation.disturbance", {"time": 3.0}, "simulation.disturbance", "neither"),
    ("simulation.disturbance", {"input": [1, 2]}, "simulation.disturbance.input", "nu=1"),
    ("simulation.disturbance", {"state": [1]}, "simulation.disturbance.state", "nx=2"),
]


@pytest.mark.parametrize("path, value, where, what", BAD, ids=[f"{b[0]}={b[1]!r}" for b in BAD])
def test_bad_spec_names_the_key(path, value, where, what):
    with pytest.raises(SpecError) as info:
        build_spec(mutate(path, value))
    message = str(info.value)
    assert message.startswith(where), message
    assert what in message, message


def test_matrix_plants_and_example_plants():
    data = tomllib.loads(bundled_specs()["dc_servo_step"][1])
    spec = build_spec(data)
    assert spec.plant.nx == 4 and spec.units["y"] == ("rad", "N m")
    data["plant"]["A"] = [[0, 1], [0, 0]]
    with pytest.raises(SpecError, match=r"plant\.B: expected a 2xm matrix; got 4x1"):
        build_spec(data)
    afti = tomllib.loads(AFTI)
    afti["plant"]["dt"] = 0.1
    with pytest.raises(SpecError, match=r"plant\.dt: not allowed with plant\.example"):
        build_spec(afti)


def test_lp_controllers_in_a_spec():
    data = mutate("controller.type", "LPMPC")
    spec = build_spec(data)
    assert type(spec.controllers["mpc"].controller).__name__ == "LPMPC"
    data["controller"]["norm"] = 2
    with pytest.raises(SpecError, match=r"^controller.norm: expected \"inf\" or 1"):
        build_spec(data)
    data["controller"]["norm"] = 1
    data["controller"]["solver"] = "osqp"
    with pytest.raises(SpecError, match="only a LinearMPC or DisturbanceFeedbackMPC takes 'solver'"):
        build_spec(data)


def test_lp_controllers_take_norm_weights_and_pwa_costs_in_a_spec():
    import recede as rc

    data = mutate("controller.type", "LPMPC")
    data["controller"]["weights"] = {"y": [[1.0], [-0.5]], "du": 0.04}  # (2, ny=1): inside the norm
    data["controller"]["costs"] = {"u": {"F": [[1.0], [-1.0], [0.0]], "g": [-0.1, -0.1, 0.0]}}
    ctrl = build_spec(data).controllers["mpc"].controller
    assert isinstance(ctrl.weights, rc.NormWeights) and ctrl.Qy.shape == (2, 1)
    np.testing.assert_array_equal(ctrl.costs["u"].g, [-0.1, -0.1, 0.0])
    same = rc.LPMPC(ctrl.model, 5, weights=rc.NormWeights(y=[[1.0], [-0.5]], du=0.04),
                    costs={"u": rc.PWACost([[1.0], [-1.0], [0.0]], [-0.1, -0.1, 0.0])},
                    constraints=rc.Constraints(u=(-2, 2)))
    x = np.array([0.3, -0.2])
    assert abs(ctrl.solve(x, r=[1.0]).cost - same.solve(x, r=[1.0]).cost) <= 1e-12 * 10
    data["controller"]["weights"]["terminal"] = "lqr"
    with pytest.raises(SpecError, match=r"^controller.weights.terminal: an LPMPC has no \"lqr\" terminal weight"):
        build_spec(data)
    del data["controller"]["weights"]["terminal"]
    data["controller"]["weights"]["y"] = [[1.0, 2.0]]
    with pytest.raises(SpecError, match=r"^controller.weights.y: expected a nx1 matrix; got 1x2"):
        build_spec(data)
    data["controller"]["weights"]["y"] = 1.0
    data["controller"]["costs"] = {"u": {"F": [[1.0]], "g": [0.0, 1.0]}}
    with pytest.raises(SpecError, match=r"^controller.costs.u.g: expected a list of 1 numbers \(one per row of F\)"):
        build_spec(data)
    data["controller"]["costs"] = {"u": {"g": [0.0]}}
    with pytest.raises(SpecError, match=r"^controller.costs.u.F: missing required key"):
        build_spec(data)
    data["controller"]["costs"] = {"v": {"F": [[1.0]]}}
    with pytest.raises(SpecError, match=r"^controller.costs.v: unknown key 'v'"):
        build_spec(data)
    data["controller"]["costs"] = {"u": {"F": [[1.0]]}}  # a linear cost on u, bounded by |u| <= 2
    assert build_spec(data).controllers["mpc"].controller.solve(x, r=[1.0]).ok
    data["controller"]["constraints"] = {}
    with pytest.raises(SpecError, match=r"^controller: The 'costs' parameter of LPMPC makes the LP unbounded"):
        build_spec(data)
    linear = mutate("controller.costs", {"u": {"F": [[1.0]]}})
    with pytest.raises(SpecError, match="only a LPMPC takes 'costs'"):
        build_spec(linear)


def test_infinity_strings_and_literals(tmp_path):
    results = run_spec(AFTI, tmp_path)
    assert results["mpc"].bounds["y"][0][0] == -np.inf


def _offset_free(kind, **keys):
    data = mutate("controller.type", kind)
    data["controller"].update(keys)
    return data


OFFSET_FREE_BAD = [
    ("OffsetFreeMPC", {"disturbance": "inputs"}, "controller.disturbance", "Did you mean 'input'"),
    ("OffsetFreeMPC", {"measured": [1]}, "controller.measured", "indices in 0..0"),
    ("OffsetFreeMPC", {"measured": [0, 0]}, "controller.measured", "distinct"),
    ("IntegralMPC", {"observer": "luenberger"}, "controller.observer", "'kalman'"),
    ("IntegralMPC", {"integral_weight": [1, 2]}, "controller.integral_weight", "len(measured)=1"),
    ("IntegralMPC", {"integral_weight": 0.0}, "controller", "integral_weight"),
    ("IntegralMPC", {"formulation": "sparse"}, "controller.formulation", "only a LinearMPC"),
]


@pytest.mark.parametrize("kind, keys, where, what", OFFSET_FREE_BAD, ids=[f"{b[0]}-{b[1]}" for b in OFFSET_FREE_BAD])
def test_bad_offset_free_keys_name_the_key(kind, keys, where, what):
    with pytest.raises(SpecError) as info:
        build_spec(_offset_free(kind, **keys))
    message = str(info.value)
    assert message.startswith(where) and what in message, message


def test_offset_free_controllers_mismatch_and_disturbance_in_a_spec():
    data = _offset_free("OffsetFreeMPC", disturbance="input", measured=[0])
    data["controllers"] = {"integral": {"type": "IntegralMPC", "horizon": 5, "weights": {"y": 1, "du": 0.04},
                                        "integral_weight": 0.1, "observer": "none"}}
    data["simulation"]["mismatch"] = {"input_gain": 1.2}
    data["simulation"]["disturbance"] = {"input": [0.5], "state": [0.0, 0.1], "time": 1.0}
    spec = build_spec(data)
    first, second = spec.controllers["mpc"].controller, spec.controllers["integral"].controller
    assert type(first).__name__ == "OffsetFreeMPC" and first.disturbance.channels == ("input integrator on u1",)
    assert type(second).__name__ == "IntegralMPC" and second.observer is None
    np.testing.assert_allclose(second.Qi, [[0.1]])
    # the controllers keep the model; the simulated plant has the stronger input
    np.testing.assert_allclose(spec.plant.B, 1.2 * spec.model.B)
    np.testing.assert_allclose(first.model.B, spec.model.B)
    # w: zero before 1 s (two 0.5 s steps), then B_plant 0.5 + [0, 0.1]
    assert spec.w.shape == (8, 2)
    np.testing.assert_allclose(spec.w[:2], 0.0)
    np.testing.assert_allclose(spec.w[2:], np.tile(spec.plant.B[:, 0] * 0.5 + [0.0, 0.1], (6, 1)))
    plain = build_spec(tomllib.loads(BASE))
    assert plain.w is None and plain.model is None


ROBUST_SPEC = """
[plant]
A = [[1.0, 1.0], [0.0, 1.0]]
B = [[1.0], [0.5]]
C = [[1.0, 0.0]]
dt = 1.0
[controller]
type = "{kind}"
horizon = 4
weights = {{ x = [1.0, 1.0], u = 10.0, terminal = "lqr" }}
constraints = {{ u = 1.0, x = 5.0 }}
disturbance = {disturbance}
{extra}
[simulation]
steps = 12
x0 = [-2.0, 0.5]
[simulation.disturbance]
set = {{ box = [[-0.01, -0.01], [0.01, 0.01]] }}
mode = "vertex"
"""
ROBUST_KINDS = {
    "TubeMPC": "epsilon = 1e-3", "RobustMPC": "", "ConstraintTighteningMPC": "K = [[-0.3, -0.9]]",
    "DisturbanceFeedbackMPC": 'solver = "osqp"', "OutputFeedbackTubeMPC": "noise = { box = 0.01 }",
}


@pytest.mark.parametrize("kind", sorted(ROBUST_KINDS))
def test_every_robust_controller_builds_and_runs_from_a_spec(kind, tmp_path):
    text = ROBUST_SPEC.format(kind=kind, disturbance="{ lo = [-0.01, -0.01], hi = [0.01, 0.01] }",
                              extra=ROBUST_KINDS[kind])
    spec = build_spec(tomllib.loads(text))
    ctrl = spec.controllers["mpc"].controller
    assert type(ctrl).__name__ == kind and ctrl.certificate().ok
    assert spec.w is not None and np.allclose(np.abs(spec.w), 0.01)  # vertex draws
    results = run_spec(text, tmp_path)
    assert max(results["mpc"].metrics()["violation"].values()) <= 1e-9


@pytest.mark.parametrize("disturbance, match", [
    ("0.1", "controller.disturbance: expected a table"),
    ("{ box = 0.1, lo = [0, 0] }", "'box' stands alone"),
    ("{ A = [[1.0, 0.0]], b = [1.0] }", "must be bounded"),
    ("{ box = [[0.1, 0.1], [0.2, 0.2]] }", "contain the origin"),
    ("{ lo = [-1] , hi = [1] }", "controller.disturbance.lo"),
])
def test_robust_spec_errors_name_the_key(disturbance, match):
    text = ROBUST_SPEC.format(kind="TubeMPC", disturbance=disturbance, extra="")
    with pytest.raises(SpecError, match=match):
        build_spec(tomllib.loads(text))


def test_offset_free_disturbance_keys_stay_strings():
    text = ROBUST_SPEC.format(kind="LinearMPC", disturbance='"output"', extra="")
    with pytest.raises(SpecError, match="only a OffsetFreeMPC or TubeMPC"):
        build_spec(tomllib.loads(text))


MATCH_SPEC = """
[plant]
A = [[1.0, 1.0], [0.0, 1.0]]
B = [[0.0], [1.0]]
C = [[1.0, 0.0]]
dt = 1.0
[controller]
horizon = 6
{weights}
match_gain = {gain}
constraints = {{ u = 1.0 }}
[simulation]
steps = 5
x0 = [1.0, 0.0]
"""


def test_match_gain_gives_the_weights_whose_unconstrained_mpc_is_that_gain():
    import recede as rc
    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.0], [1.0]])
    K, _ = rc.dlqr(A, B, np.diag([2.0, 0.5]), 3.0)
    spec = build_spec(tomllib.loads(MATCH_SPEC.format(weights="", gain=K.tolist())))
    law = rc.mpc.linear_law(spec.controllers["mpc"].controller)
    np.testing.assert_allclose(law.Kx, K, atol=1e-6)


@pytest.mark.parametrize("weights, gain, match", [
    ("weights = { u = 1.0 }", [[-0.3, -0.9]], "replace weights"),
    ("", [[0.5, 0.5]], "stabilise"),
    ("", [[-0.3]], "1x2"),
])
def test_match_gain_errors(weights, gain, match):
    with pytest.raises(SpecError, match=match):
        build_spec(tomllib.loads(MATCH_SPEC.format(weights=weights, gain=gain)))


def test_scaling_is_only_for_linear_mpc_and_only_auto():
    text = MATCH_SPEC.format(weights="weights = { y = 1.0, u = 0.1 }", gain="[[-0.3, -0.9]]").replace(
        "match_gain = [[-0.3, -0.9]]", 'scaling = "auto"')
    ctrl = build_spec(tomllib.loads(text)).controllers["mpc"].controller
    assert type(ctrl).__name__ == "ScaledMPC"
    with pytest.raises(SpecError, match="scaling"):
        build_spec(tomllib.loads(text.replace('"auto"', '"manual"')))


def test_sampled_adaptive_controllers_take_their_constructor_arguments():
    data = tomllib.loads(bundled_specs()["mrac"][1])
    spec = build_spec(data)
    ctrl = spec.controllers["mit"].controller
    assert type(ctrl).__name__ == "SampledController" and ctrl.dt == spec.plant.dt
    assert ctrl.design.rule == "mit" and ctrl.design.gamma == 5.0
    l1 = build_spec(tomllib.loads(bundled_specs()["l1_adaptive"][1])).controllers["l1"].controller
    np.testing.assert_array_equal(l1.design.A_m, [[0.0, 1.0], [-1.0, -1.4]])
    assert l1.substeps == 2
    for change, where, says in [({"gama": 5.0}, "controllers.mit.gama", "Did you mean 'gamma'"),
                                ({"rule": "mitt"}, "controllers.mit", "rule"),
                                ({"gamma": "fast"}, "controllers.mit", "'gamma' parameter of MRAC must be a finite number"),
                                ({"substeps": 0}, "controllers.mit.substeps", ">= 1")]:
        bad = copy.deepcopy(data)
        bad["controllers"]["mit"].update(change)
        with pytest.raises(SpecError, match=where) as err:
            build_spec(bad)
        assert says in str(err.value)
    bad = copy.deepcopy(data)
    del bad["controllers"]["mit"]["b_m"]
    with pytest.raises(SpecError, match=r"controllers.mit.b_m: missing"):
        build_spec(bad)
    bad = copy.deepcopy(data)
    bad["plant"].update(A=[[-1.0, 0.0], [0.0, -2.0]], B=[[0.5], [1.0]], C=[[1.0, 0.0]])
    del bad["plant"]["names"]
    with pytest.raises(SpecError, match="controllers.lyapunov: a MRAC drives one input from the full state"):
        build_spec(bad)


def test_an_example_plant_alone_runs_the_examples_own_controllers(tmp_path):
    from recede.examples import afti16

    example = afti16()
    spec = build_spec({"plant": {"example": "afti16"}})
    assert list(spec.controllers) == list(example.controllers)
    assert spec.steps == example.steps and spec.preview == example.preview
    np.testing.assert_array_equal(spec.x0, example.x0)
    shorter = build_spec({"plant": {"example": "afti16"}, "simulation": {"steps": 7, "x0": [0, 0, 0, 1]}})
    assert shorter.steps == 7 and shorter.x0[3] == 1.0
    results = run_spec('[plant]\nexample = "afti16"\n[simulation]\nsteps = 20\n', tmp_path)
    direct = example.simulate()
    np.testing.assert_allclose(results[example.label].u, direct.u[:20], atol=1e-9)
    with pytest.raises(SpecError, match="simulation: missing"):
        build_spec({"plant": {"A": [[1.0]], "B": [[1.0]], "dt": 1.0}, "controller": {"horizon": 2, "weights": {"u": 1.0}}})


def test_plant_options_are_the_examples_keyword_arguments():
    spec = build_spec({"plant": {"example": "quadcopter", "options": {"mode": "rti"}}})
    assert list(spec.controllers) == ["rti", "sqp", "ltv"] and spec.steps == 60
    with pytest.raises(SpecError, match="plant.options.mood: unknown key 'mood'. Did you mean 'mode'"):
        build_spec({"plant": {"example": "quadcopter", "options": {"mood": "rti"}}})
    with pytest.raises(SpecError, match="plant: .*mode"):
        build_spec({"plant": {"example": "quadcopter", "options": {"mode": "fast"}}})
    with pytest.raises(SpecError, match="plant.options: only with plant.example"):
        build_spec({"plant": {"A": [[1.0]], "B": [[1.0]], "dt": 1.0, "options": {}}})


def test_formulation_takes_auto_and_lists_it_among_the_choices():
    """The default formulation ("auto", docs/numerics.md) can be written in a spec; a wrong one names all three."""
    for choice in ("auto", "condensed", "sparse"):
        spec = build_spec(mutate("controller.formulation", choice))
        (entry,) = spec.controllers.values()
        assert entry.controller.params["formulation"] == choice
    with pytest.raises(SpecError, match="controller.formulation") as info:
        build_spec(mutate("controller.formulation", "dense"))
    assert all(name in str(info.value) for name in ("auto", "condensed", "sparse"))
