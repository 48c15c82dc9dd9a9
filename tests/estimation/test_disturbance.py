"""Disturbance models, the augmented model, detectability checks and offset-free estimation."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, RecedeError, UnknownParameterError
from recede.estimation import (
    DisturbanceModel,
    KalmanFilter,
    SteadyStateKalmanFilter,
    augment,
    input_disturbance_model,
    output_disturbance_model,
)


def stable_plant():
    A = [[0.9, 0.1], [0.0, 0.7]]
    return rc.LinearSystem(A, [[0.0], [1.0]], [[1.0, 0.0]], dt=0.1)


def plant_with_integrator_on_y2():
    """x2 is a pure integrator and y2 measures it: an output integrator on y2 is undetectable."""
    return rc.LinearSystem(np.diag([0.5, 1.0]), [[1.0], [1.0]], np.eye(2), dt=1.0)


def test_augmented_matrices_are_exact():
    sys = rc.LinearSystem([[0.9, 0.1], [0.0, 0.7]], [[0.0], [1.0]], [[1.0, 0.0], [0.0, 2.0]], [[0.0], [0.3]],
                          dt=0.1, Bv=[[0.2], [0.0]], Dv=[[0.0], [1.0]])
    Bd, Dd = np.array([[1.0], [0.5]]), np.array([[0.0], [1.0]])
    Abar, Cbar = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[1.0, 0.0]])
    Atilde, Ctilde = np.array([[0.8]]), np.array([[1.0], [0.0]])
    model = DisturbanceModel(Bd, Dd, Abar=Abar, Cbar=Cbar, Atilde=Atilde, Ctilde=Ctilde, names=["ramp", "slope"])
    aug = augment(sys, model)
    A_expected = np.array([
        [0.9, 0.1, 1.0, 0.0, 0.0],
        [0.0, 0.7, 0.5, 0.0, 0.0],
        [0.0, 0.0, 1.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.8],
    ])
    assert_array_equal(aug.A, A_expected)
    assert_array_equal(aug.B, [[0.0], [1.0], [0.0], [0.0], [0.0]])
    assert_array_equal(aug.C, [[1.0, 0.0, 0.0, 0.0, 1.0], [0.0, 2.0, 1.0, 0.0, 0.0]])
    assert_array_equal(aug.D, sys.D)
    assert_array_equal(aug.Bv, [[0.2], [0.0], [0.0], [0.0], [0.0]])
    assert_array_equal(aug.Dv, sys.Dv)
    assert aug.names["x"] == ("x1", "x2", "ramp", "slope", "m1")
    assert aug.dt == sys.dt
    assert (model.nd, model.nxd, model.nxm) == (1, 2, 1)


def test_output_disturbance_model_default_is_output_integrators():
    sys = rc.LinearSystem([[0.9, 0.1], [0.0, 0.7]], [[0.0], [1.0]], np.eye(2), dt=0.1)
    model = output_disturbance_model(sys)
    assert_array_equal(model.Bd, np.zeros((2, 2)))
    assert_array_equal(model.Dd, np.eye(2))
    assert model.channels == ("output integrator on y1", "output integrator on y2")
    assert model.names == ("d_y1", "d_y2")
    only_second = output_disturbance_model(sys, measured=[1])
    assert_array_equal(only_second.Dd, [[0.0], [1.0]])


def test_output_integrator_on_integrating_output_raises_naming_channel():
    sys = plant_with_integrator_on_y2()
    with pytest.raises(InvalidParameterError,
                       match=r"output integrator on y2 makes the augmented model undetectable \(mode at z = 1\)"):
        output_disturbance_model(sys, fallback=False)


def test_hand_built_output_integrators_raise_naming_the_state():
    sys = plant_with_integrator_on_y2()
    model = DisturbanceModel(np.zeros((2, 2)), np.eye(2), names=["dy1", "dy2"])
    with pytest.raises(InvalidParameterError, match=r"disturbance state dy2 makes .* undetectable \(mode at z = 1\)"):
        augment(sys, model)


def test_default_model_falls_back_to_input_integrator():
    sys = plant_with_integrator_on_y2()
    model = output_disturbance_model(sys)
    assert model.channels == ("output integrator on y1", "input integrator on u1")
    assert_array_equal(model.Bd, [[0.0, 1.0], [0.0, 1.0]])
    assert_array_equal(model.Dd, [[1.0, 0.0], [0.0, 0.0]])
    aug = augment(sys, model)            # detectable: no error
    assert aug.nx == 4


def test_fallback_exhausted_raises():
    sys = rc.LinearSystem(np.eye(2), [[1.0], [1.0]], np.eye(2), dt=1.0)
    with pytest.raises(InvalidParameterError, match="output integrator on y2.*no unused input integrator"):
        output_disturbance_model(sys)


def test_more_integrators_than_measured_outputs_is_rejected():
    sys = stable_plant()
    model = DisturbanceModel(np.eye(2), np.zeros((1, 2)))
    with pytest.raises(InvalidParameterError, match="cannot exceed the number of measured outputs"):
        augment(sys, model)
    two_outputs = rc.LinearSystem([[0.9, 0.1], [0.0, 0.7]], np.eye(2), np.eye(2), dt=0.1)
    with pytest.raises(InvalidParameterError, match="cannot exceed"):
        input_disturbance_model(two_outputs, measured=[0])


def test_noise_integrator_clashing_with_output_integrator_is_named():
    sys = stable_plant()
    model = DisturbanceModel([[0.0], [0.0]], [[1.0]], Atilde=[[1.0]], Ctilde=[[1.0]])
    with pytest.raises(InvalidParameterError, match="cannot exceed"):
        augment(sys, model)
    two = rc.LinearSystem([[0.9, 0.1], [0.0, 0.7]], [[0.0], [1.0]], np.eye(2), dt=0.1)
    clash = DisturbanceModel([[0.0], [0.0]], [[1.0], [0.0]], Atilde=[[1.0]], Ctilde=[[1.0], [0.0]])
    with pytest.raises(InvalidParameterError, match="measurement-noise state m1 makes"):
        augment(two, clash)


def test_input_disturbance_model():
    sys = rc.LinearSystem([[0.9, 0.1], [0.0, 0.7]], [[0.0], [1.0]], np.eye(2), [[0.0], [0.2]], dt=0.1)
    model = input_disturbance_model(sys)
    assert_array_equal(model.Bd, sys.B)
    assert_array_equal(model.Dd, sys.D)
    assert model.channels == ("input integrator on u1",)
    aug = augment(sys, model)
    assert_array_equal(aug.A[:2, 2], sys.B[:, 0])


def test_undetectable_plant_is_reported_as_the_plant():
    sys = rc.LinearSystem(np.diag([1.0, 0.5]), np.ones((2, 1)), [[0.0, 1.0]], dt=1.0)
    with pytest.raises(InvalidParameterError, match="plant .* not detectable"):
        output_disturbance_model(sys)


def run_open_loop(observer, plant_A, plant_B, C, offset, steps, u=0.5, x0=None):
    x = np.zeros(plant_A.shape[0]) if x0 is None else np.array(x0, dtype=float)
    state = observer.initial_state()
    for _ in range(steps):
        y = C @ x + offset
        filtered = observer.update(state, y)
        state = observer.predict(filtered, [u])
        x = plant_A @ x + plant_B @ [u]
    return y, filtered, state


def test_output_disturbance_observer_estimates_constant_offset_exactly():
    sys = stable_plant()
    model = output_disturbance_model(sys)
    aug = augment(sys, model)
    kf = SteadyStateKalmanFilter(aug, np.diag([1e-4, 1e-4, 1e-2]), 1e-2)
    offset = np.array([0.7])
    y, filtered, _ = run_open_loop(kf, sys.A, sys.B, sys.C, offset, 300, x0=[1.0, -1.0])
    assert_allclose(aug.C @ filtered.x, y, atol=1e-9)
    assert_allclose(filtered.x[2], offset[0], atol=1e-9)          # the disturbance estimate is the offset
    assert_allclose(filtered.x[:2], np.linalg.solve(np.eye(2) - sys.A, sys.B[:, 0] * 0.5), atol=1e-9)


def test_offset_free_output_estimate_despite_model_mismatch():
    sys = stable_plant()
    aug = augment(sys, output_disturbance_model(sys))
    true_A = np.array([[0.85, 0.15], [0.0, 0.6]])        # the real plant differs from the model
    true_B = np.array([[0.05], [1.2]])
    for observer in (SteadyStateKalmanFilter(aug, np.diag([1e-4, 1e-4, 1e-2]), 1e-2),
                     KalmanFilter(aug, np.diag([1e-4, 1e-4, 1e-2]), 1e-2)):
        y, filtered, state = run_open_loop(observer, true_A, true_B, sys.C, np.array([-0.3]), 400)
        assert_allclose(aug.C @ filtered.x, y, atol=1e-8)     # zero error on the measured output
        assert_allclose(aug.C @ state.x, y, atol=1e-8)        # the prediction too, at steady state


def test_fallback_model_is_offset_free_on_integrating_plant():
    sys = plant_with_integrator_on_y2()
    aug = augment(sys, output_disturbance_model(sys))
    kf = SteadyStateKalmanFilter(aug, np.diag([1e-3, 1e-3, 1e-2, 1e-2]), np.diag([1e-2, 1e-2]))
    offset = np.array([0.2, 0.0])
    state = kf.initial_state()
    x = np.zeros(2)
    u_true, u_model = 0.0, np.array([0.0])                  # an unknown constant input bias of 0.1
    for _ in range(400):
        y = sys.C @ x + offset
        filtered = kf.update(state, y)
        state = kf.predict(filtered, u_model)
        x = sys.A @ x + sys.B[:, 0] * (u_true + 0.1)
    assert_allclose(aug.C @ filtered.x, y, atol=1e-8)
    assert_allclose(filtered.x[3], 0.1, atol=1e-8)            # the input integrator finds the bias


def test_disturbance_model_is_frozen_and_summarised():
    model = output_disturbance_model(stable_plant())
    with pytest.raises(AttributeError):
        model.Bd = np.zeros((2, 1))
    with pytest.raises(ValueError):
        model.Dd[0, 0] = 2.0
    assert "nd=1" in repr(model) and "nx=2" in repr(model)


BAD_INPUTS = {
    "Dd columns differ": (lambda: DisturbanceModel(np.zeros((2, 1)), np.zeros((1, 2))), DimensionError),
    "Bd empty": (lambda: DisturbanceModel(np.zeros((2, 0)), np.zeros((1, 0))), InvalidParameterError),
    "Abar not square": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], Abar=np.ones((1, 2))), DimensionError),
    "Cbar needed": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], Abar=np.eye(2)), DimensionError),
    "Cbar wrong shape": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], Cbar=np.eye(2)), DimensionError),
    "Atilde alone": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], Atilde=[[0.5]]), InvalidParameterError),
    "Ctilde rows": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], Atilde=[[0.5]], Ctilde=[[1.0], [1.0]]),
                    DimensionError),
    "names length": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], names=["a", "b"]), InvalidParameterError),
    "names not str": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], names=[1]), InvalidParameterError),
    "Bd NaN": (lambda: DisturbanceModel([[np.nan], [0.0]], [[1.0]]), InvalidParameterError),
    "unknown keyword": (lambda: DisturbanceModel(np.zeros((2, 1)), [[1.0]], A_bar=np.eye(1)), UnknownParameterError),
    "augment wrong nx": (lambda: augment(stable_plant(), DisturbanceModel(np.zeros((3, 1)), [[1.0]])),
                         DimensionError),
    "augment wrong ny": (lambda: augment(stable_plant(), DisturbanceModel(np.zeros((2, 1)), [[1.0], [1.0]])),
                         DimensionError),
    "augment not a model": (lambda: augment(stable_plant(), np.eye(2)), InvalidParameterError),
    "augment not a system": (lambda: augment(np.eye(2), output_disturbance_model(stable_plant())),
                             InvalidParameterError),
    "augment measured out of range": (
        lambda: augment(stable_plant(), output_disturbance_model(stable_plant()), measured=[1]),
        InvalidParameterError),
    "augment unknown keyword": (lambda: augment(stable_plant(), output_disturbance_model(stable_plant()), check=1),
                                UnknownParameterError),
    "output model measured out of range": (lambda: output_disturbance_model(stable_plant(), measured=[3]),
                                           InvalidParameterError),
    "output model fallback not bool": (lambda: output_disturbance_model(stable_plant(), fallback="yes"),
                                       InvalidParameterError),
    "output model unknown keyword": (lambda: output_disturbance_model(stable_plant(), outputs=[0]),
                                     UnknownParameterError),
    "input model unknown keyword": (lambda: input_disturbance_model(stable_plant(), inputs=[0]),
                                    UnknownParameterError),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_inputs_raise(case):
    make, error = BAD_INPUTS[case]
    with pytest.raises(error) as info:
        make()
    assert isinstance(info.value, RecedeError)


def test_disturbance_models_and_offset_free_controllers_pickle():
    import pickle

    import recede as rc

    plant = rc.examples.afti16().plant
    model = rc.estimation.output_disturbance_model(plant)
    clone = pickle.loads(pickle.dumps(model))
    for key in ("Bd", "Dd", "Abar", "Cbar", "Atilde", "Ctilde"):
        np.testing.assert_array_equal(getattr(clone, key), getattr(model, key))
    assert clone.names == model.names and clone.channels == model.channels
    ctrl = rc.OffsetFreeMPC(plant, 5, disturbance=model, weights=rc.Weights(y=[1.0, 1.0], du=[0.1, 0.1]))
    again = pickle.loads(pickle.dumps(ctrl))
    y = np.array([0.1, -0.2])
    np.testing.assert_allclose(again.solve(y, r=[0.0, 1.0]).u, ctrl.solve(y, r=[0.0, 1.0]).u, atol=1e-12)


# -- survivors of the mutation run (docs/testing.md) ---------------------------------------------------------
def test_disturbance_model_default_names_and_summary_with_more_disturbances_than_outputs():
    from recede.estimation import DisturbanceModel
    model = DisturbanceModel(np.zeros((3, 2)), np.ones((1, 2)))
    assert model.names == ("d1", "d2")
    assert repr(model) == "DisturbanceModel(nx=3, ny=1, nd=2, nxd=2)"
    assert DisturbanceModel(np.zeros((3, 2)), np.ones((1, 2)), names=("a", "b")).names == ("a", "b")
    with pytest.raises(InvalidParameterError, match="names"):
        DisturbanceModel(np.zeros((3, 2)), np.ones((1, 2)), names="ab")
    with pytest.raises(InvalidParameterError, match="names"):
        DisturbanceModel(np.zeros((3, 2)), np.ones((1, 2)), names=7)


def _pbh_detectable(A, C):
    """Detectable by the PBH rank test written out: rank [z I - A; C] = n at every |z| >= 1."""
    n = A.shape[0]
    return all(np.linalg.matrix_rank(np.vstack([z * np.eye(n) - A, C]), tol=1e-9) == n
               for z in np.linalg.eigvals(A) if abs(z) >= 1.0 - 1e-9)


def test_the_plant_check_of_augment_and_input_disturbance_model_names_the_plant():
    sys = rc.LinearSystem(np.diag([1.0, 0.5]), np.ones((2, 1)), [[0.0, 1.0]], dt=1.0)
    with pytest.raises(InvalidParameterError, match=r"^The plant given to augment is not detectable"):
        augment(sys, DisturbanceModel(np.zeros((2, 1)), [[1.0]]))
    with pytest.raises(InvalidParameterError, match=r"^The plant given to input_disturbance_model is not detectable"):
        input_disturbance_model(sys)


def test_a_plant_mode_seen_only_through_another_state_is_not_blamed_on_a_disturbance():
    # x1 is an integrator seen only through x2 (y = x2): the plant is observable, and so is the plant with an
    # output integrator on y2, although the leading block (x1 alone, C = 0) is not.
    sys = rc.LinearSystem([[1.0, 0.0], [1.0, 0.5]], [[0.0], [1.0]], [[0.0, 1.0], [0.0, 1.0]], dt=1.0)
    aug = augment(sys, DisturbanceModel(np.zeros((2, 1)), [[0.0], [1.0]]))
    assert _pbh_detectable(aug.A, aug.C)
    assert aug.nx == 3


def test_the_first_disturbance_state_that_breaks_detectability_is_named():
    # d1 enters nothing (invisible), d2 is an output integrator on y2: d1 is the culprit, not d2
    sys = rc.LinearSystem([[0.5]], [[1.0]], [[1.0], [0.0]], dt=1.0)
    model = DisturbanceModel(np.zeros((1, 2)), [[0.0, 0.0], [0.0, 1.0]])
    with pytest.raises(InvalidParameterError,
                       match=r"^The disturbance state d1 makes the augmented model undetectable"):
        augment(sys, model)


def test_coupled_disturbance_states_are_checked_together():
    # Abar couples d1 and d2 both ways, d1 is seen only through d2 (y = x + d2): detectable as a whole,
    # although (x, d1) alone is not; a third state that enters nothing is then found and named.
    sys = rc.LinearSystem([[0.5]], [[1.0]], [[1.0]], dt=1.0)
    Abar = [[1.0, 0.1], [0.1, 0.5]]
    aug = augment(sys, DisturbanceModel(np.zeros((1, 2)), [[0.0, 1.0]], Abar=Abar))
    assert _pbh_detectable(aug.A, aug.C)
    Abar3 = [[1.0, 0.1, 0.0], [0.1, 0.5, 0.0], [0.0, 0.0, 1.0]]
    A3 = np.zeros((4, 4))
    A3[0, 0], A3[1:, 1:] = 0.5, Abar3
    assert not _pbh_detectable(A3, np.array([[1.0, 0.0, 1.0, 0.0]]))
    with pytest.raises(InvalidParameterError,
                       match=r"^The disturbance state d3 makes the augmented model undetectable"):
        augment(sys, DisturbanceModel(np.zeros((1, 3)), [[0.0, 1.0, 0.0]], Abar=Abar3))


def test_integrator_models_have_no_noise_states():
    sys = stable_plant()
    for model in (output_disturbance_model(sys), input_disturbance_model(sys)):
        assert model.nxm == 0 and model.Atilde.shape == (0, 0) and model.Ctilde.shape == (sys.ny, 0)
        assert "nxm" not in repr(model)
    noisy = DisturbanceModel(np.zeros((1, 1)), [[1.0]], Abar=[[0.5]], Atilde=[[1.0]], Ctilde=[[1.0]])
    assert repr(noisy) == "DisturbanceModel(nx=1, ny=1, nd=1, nxd=1, nxm=1)"
