"""The design review: one design per finding that triggers it, clean designs that trigger none."""

import warnings

import numpy as np
import pytest

import recede as rc
from recede.errors import InvalidParameterError, RecedeWarning, UnknownParameterError
from recede.estimation import DisturbanceModel, input_disturbance_model
from recede.mpc import CHECKS, IntegralMPC, OffsetFreeMPC, review


def tracking_model():
    return rc.LinearSystem.from_transfer_function([1.0], [1.0, 0.4, 1.0], 0.5)


def checks(findings):
    return [f.check for f in findings]


def double_integrator_mpc(horizon):
    plant = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.0], [1.0]], dt=1.0)
    return rc.LinearMPC(plant, horizon, weights=rc.Weights(x=1.0, u=0.1, terminal="lqr"),
                        constraints=rc.Constraints(x=(-5, 5), u=(-1, 1), terminal_set="mpi"))


def clean_designs():
    model = tracking_model()
    weights, limits = rc.Weights(y=1.0, du=0.04), rc.Constraints(u=(-2, 2), y=(-3, 3), soft={"y": 1e5})
    return {
        "LinearMPC": rc.LinearMPC(model, 10, weights=weights, constraints=limits),
        "LPMPC": rc.LPMPC(model, 10, weights=rc.Weights(y=1.0, u=0.1), constraints=limits),
        "OffsetFreeMPC": OffsetFreeMPC(model, 10, weights=weights, constraints=limits),
        "IntegralMPC": IntegralMPC(model, 10, weights=weights, constraints=limits),
        "terminal set, long enough": double_integrator_mpc(10),
    }


@pytest.mark.parametrize("name", sorted(clean_designs()))
def test_clean_designs_trigger_nothing(name):
    ctrl = clean_designs()[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning fails the test
        assert review(ctrl) == []


def test_short_horizon_for_the_terminal_set():
    findings = review(double_integrator_mpc(2), warn=False)
    assert checks(findings) == ["terminal_horizon"]
    assert 0.5 < findings[0].value < 0.95 and "N = 6" in findings[0].message
    # the independent route: sample states and ask the QPs. Some are feasible with N = 3 (and N = 6) and
    # infeasible with N = 2 -- the states the finding is about; none is feasible with 2 but not with 6.
    short, longer, enough = double_integrator_mpc(2), double_integrator_mpc(3), double_integrator_mpc(6)
    grid = np.array([[a, b] for a in np.linspace(-5, 5, 21) for b in np.linspace(-3, 3, 13)])
    ok = {N: np.array([c.solve(x).ok for x in grid]) for N, c in ((2, short), (3, longer), (6, enough))}
    assert np.any(ok[3] & ~ok[2]) and not np.any(ok[2] & ~ok[6])
    assert review(enough, warn=False) == []


def test_ill_conditioned_hessian():
    g = 1e-2  # two channels in very different units (the notes' "Scaling" slide)
    plant = rc.LinearSystem(np.diag([0.9, 0.9]), np.diag([g, 1 / g]), dt=1.0)
    mpc = rc.LinearMPC(plant, 5, weights=rc.Weights(y=1.0, du=1e-3))
    findings = review(mpc, warn=False)
    assert checks(findings) == ["hessian_condition"]
    assert findings[0].value == pytest.approx(np.linalg.cond(mpc.qp.H), rel=1e-6)
    assert findings[0].value > 1e8
    sparse = mpc.replace(formulation="sparse")
    assert checks(review(sparse, warn=False)) == ["hessian_condition"]  # judged on the condensed Hessian
    assert review(mpc, warn=False, hessian_condition=1e10) == []


def test_nearly_undetectable_disturbance_model():
    # a plant mode at z = 0.99999 next to an output integrator at z = 1: detectable, but barely
    slow = rc.LinearSystem(np.diag([0.99999, 0.5]), [[1.0], [1.0]], [[1.0, 1.0]], dt=1.0)
    weights = rc.Weights(y=1.0, du=0.04)
    findings = review(OffsetFreeMPC(slow, 10, weights=weights), warn=False)
    assert checks(findings) == ["disturbance_model"] and findings[0].value < 1e-3
    assert "nearly undetectable" in findings[0].message
    fast = rc.LinearSystem(np.diag([0.9, 0.5]), [[1.0], [1.0]], [[1.0, 1.0]], dt=1.0)
    assert review(OffsetFreeMPC(fast, 10, weights=weights), warn=False) == []


def test_fewer_integrators_than_measured_outputs():
    afti = rc.examples.afti16_plant()
    weights = rc.Weights(y=[100, 100], du=[1e-4, 1e-4])
    one = OffsetFreeMPC(afti, 10, weights=weights, disturbance=DisturbanceModel(afti.B[:, :1], np.zeros((2, 1))))
    findings = review(one, warn=False)
    assert checks(findings) == ["disturbance_model"] and findings[0].value == 1.0
    assert "1 integrator(s) for 2 measured outputs" in findings[0].message
    # and it is real: a bias on the other input leaves an offset, which input integrators remove
    plant_w = np.tile(afti.B @ [0.0, 0.5], (300, 1))
    r = [0.0, 1.0]
    offset = rc.simulate(afti, one, np.zeros(4), 300, r=r, w=plant_w).y[-1] - r
    both = OffsetFreeMPC(afti, 10, weights=weights, disturbance=input_disturbance_model(afti))
    assert review(both, warn=False) == []
    fixed = rc.simulate(afti, both, np.zeros(4), 300, r=r, w=plant_w).y[-1] - r
    assert np.abs(offset).max() > 1e-2 and np.abs(fixed).max() < 1e-5


def test_afti16_disturbance_models_pass():
    # AFTI-16's phugoid (|z| = 0.99963) is close to z = 1 and hard to observe by itself: the absolute PBH value
    # of the augmented model is small (~1e-6) for output and input integrators alike, but no smaller than the
    # plant's own allows (ratio ~0.01), so the disturbance model is not blamed for it
    afti = rc.examples.afti16_plant()
    weights = rc.Weights(y=[100, 100], du=[1e-4, 1e-4])
    for disturbance in (None, input_disturbance_model(afti)):
        assert review(OffsetFreeMPC(afti, 10, weights=weights, disturbance=disturbance), warn=False) == []


def test_integral_action_nearly_impossible():
    # zero of the plant at z = 0.99999 (controllable canonical form of (z - 0.99999) / ((z - 0.5)(z - 0.6)))
    plant = rc.LinearSystem([[1.1, -0.3], [1.0, 0.0]], [[1.0], [0.0]], [[1.0, -0.99999]], dt=1.0)
    ctrl = IntegralMPC(plant, 10, weights=rc.Weights(y=1.0, du=0.04))
    assert checks(review(ctrl, warn=False)) == ["integral_action"]
    healthy = rc.LinearSystem([[1.1, -0.3], [1.0, 0.0]], [[1.0], [0.0]], [[1.0, -0.2]], dt=1.0)
    assert review(IntegralMPC(healthy, 10, weights=rc.Weights(y=1.0, du=0.04)), warn=False) == []


def test_weights_of_very_different_scales_after_scaling_by_ranges():
    model = tracking_model()
    findings = review(rc.LinearMPC(model, 10, weights=rc.Weights(y=1e5, du=1e-4)), warn=False)
    assert checks(findings) == ["weight_scales"] and findings[0].value == pytest.approx(1e9)
    assert "Rdu[0,0]" in findings[0].message and "Qy[0,0]" in findings[0].message
    # a tiny input weight on an input that ranges over +-1e4 is not small: (1e-8 * 1e8) = 1
    ranged = rc.LinearMPC(model, 10, weights=rc.Weights(y=1.0, u=1e-8), constraints=rc.Constraints(u=(-1e4, 1e4)))
    assert review(ranged, warn=False) == []
    unranged = rc.LinearMPC(model, 10, weights=rc.Weights(y=1.0, u=1e-8))
    assert checks(review(unranged, warn=False)) == ["weight_scales"]
    # LPMPC's weights act inside a norm, so a range enters once, not squared: 1e-10 * 1e2 against 1e-10 * 1e4
    limits, tiny = rc.Constraints(u=(-1e2, 1e2)), rc.Weights(y=1.0, u=1e-10)
    assert checks(review(rc.LPMPC(model, 10, weights=tiny, constraints=limits), warn=False)) == ["weight_scales"]
    assert review(rc.LinearMPC(model, 10, weights=tiny, constraints=limits), warn=False) == []


def test_hard_output_constraints():
    model = tracking_model()
    weights = rc.Weights(y=1.0, du=0.04)
    hard = rc.LinearMPC(model, 10, weights=weights, constraints=rc.Constraints(u=(-2, 2), y=(-3, 3)))
    findings = review(hard, warn=False)
    assert checks(findings) == ["hard_output_constraints"] and findings[0].value == 2.0
    polytope = rc.Constraints(y=rc.Polytope([[1.0]], [3.0]))
    assert checks(review(rc.LinearMPC(model, 10, weights=weights, constraints=polytope), warn=False)) == [
        "hard_output_constraints"]
    # state bounds count too when an observer estimates the state; not with state feedback
    states = rc.Constraints(x=(-10, 10))
    assert checks(review(OffsetFreeMPC(model, 10, weights=weights, constraints=states), warn=False)) == [
        "hard_output_constraints"]
    assert review(rc.LinearMPC(model, 10, weights=weights, constraints=states), warn=False) == []


def test_findings_are_warnings_and_documented():
    model = tracking_model()
    ctrl = rc.LinearMPC(model, 10, weights=rc.Weights(y=1e5, du=1e-4), constraints=rc.Constraints(y=(-3, 3)))
    with pytest.warns(RecedeWarning) as record:
        findings = review(ctrl)
    assert len(record) == len(findings) == 2
    assert all(f.check in CHECKS for f in findings) and "weight_scales" in str(record[0].message)
    assert str(findings[1]).startswith("hard_output_constraints: ")
    with pytest.raises(InvalidParameterError, match="LinearMPC"):
        review("mpc")
    with pytest.raises(UnknownParameterError):
        review(ctrl, strict=True)
    with pytest.raises(InvalidParameterError):
        review(ctrl, hessian_condition=0.5)
