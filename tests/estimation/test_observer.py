"""LuenbergerObserver: placed poles, a given gain, convergence, a singular A."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import recede as rc
from recede.errors import DimensionError, InvalidParameterError
from recede.estimation import EstimatorState, KalmanFilter, LuenbergerObserver, SteadyStateKalmanFilter
from support.estimation_cases import A, B, C, Q, R, plant


def test_luenberger_places_requested_poles():
    poles = [0.1, 0.2, 0.3]
    obs = LuenbergerObserver(plant(), poles=poles)
    assert_allclose(np.sort(np.linalg.eigvals(A - obs.L @ C).real), poles, atol=1e-8)
    assert_allclose(np.sort(np.linalg.eigvals(A - A @ obs.M @ C).real), poles, atol=1e-8)
    assert_allclose(np.sort(obs.poles.real), poles, atol=1e-8)
    complex_poles = [0.5, 0.3 + 0.2j, 0.3 - 0.2j]
    single = LuenbergerObserver(plant(), poles=complex_poles, measured=[0])
    got = np.linalg.eigvals(A - single.L @ C[:1])
    assert_allclose(np.sort_complex(got), np.sort_complex(np.array(complex_poles)), atol=1e-8)


def test_luenberger_with_singular_A():
    A0 = np.diag([0.0, 0.5])
    sys = rc.LinearSystem(A0, [[1.0], [1.0]], [[1.0, 1.0]], dt=1.0)
    obs = LuenbergerObserver(sys, poles=[0.0, 0.2])
    assert_allclose(obs.L, A0 @ obs.M, atol=1e-12)
    assert_allclose(np.sort(obs.poles.real), [0.0, 0.2], atol=1e-8)
    with pytest.raises(InvalidParameterError, match="singular"):
        LuenbergerObserver(sys, poles=[0.1, 0.2])


def test_luenberger_estimate_converges_to_true_state():
    obs = LuenbergerObserver(plant(), poles=[0.0, 0.1, 0.2])
    x, state = np.array([1.0, -2.0, 0.5]), obs.initial_state()
    for k in range(40):
        u = np.array([np.cos(k)])
        _, state = obs.step(state, C @ x, u)
        x = A @ x + B @ u
    assert np.max(np.abs(x - state.x)) < 1e-8


def test_luenberger_given_gain():
    M = SteadyStateKalmanFilter(plant(), Q, R).M
    obs = LuenbergerObserver(plant(), gain=M)
    assert_allclose(obs.M, M)
    assert obs.initial_state().P is None
    with pytest.raises(InvalidParameterError, match="unstable"):
        LuenbergerObserver(plant(), gain=np.zeros((3, 2)) - 5.0)


def test_observers_and_filters_pickle_and_estimate_alike():
    """The immutability guard must not block unpickling (monte_carlo ships observers to workers)."""
    import pickle

    from recede.estimation import KalmanFilter

    observers = [LuenbergerObserver(plant(), poles=[0.1, 0.2, 0.3]), SteadyStateKalmanFilter(plant(), Q, R),
                 KalmanFilter(plant(), Q, R, P0=np.eye(3))]
    y, u = np.array([0.3, -0.1]), np.array([0.2])
    for obs in observers:
        clone = pickle.loads(pickle.dumps(obs))
        assert type(clone) is type(obs)
        a = obs.update(obs.initial_state(), y[: C.shape[0]], u)
        b = clone.update(clone.initial_state(), y[: C.shape[0]], u)
        assert_allclose(b.x, a.x, atol=0)
        with pytest.raises(AttributeError, match="immutable"):
            clone.system = None


# -- survivors of the mutation run (docs/testing.md) ---------------------------------------------------------
def test_states_and_observers_summarise_themselves():
    from recede.estimation import EstimatorState, KalmanFilter, LuenbergerObserver, SteadyStateKalmanFilter
    assert repr(EstimatorState(np.array([1.0, 2.123456]))) == "EstimatorState(nx=2, x=[1.     2.1235], P=None)"
    assert repr(EstimatorState(np.zeros(3), np.eye(3))) == "EstimatorState(nx=3, x=[0. 0. 0.], P=<(3, 3)>)"
    s = rc.LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], [[1.0, 0.0]], dt=1.0)
    assert repr(KalmanFilter(s, 0.1, 0.2)) == "KalmanFilter(nx=2, nu=1, measured=(0,), time-varying)"
    assert repr(SteadyStateKalmanFilter(s, 0.1, 0.2)) == \
        "SteadyStateKalmanFilter(nx=2, nu=1, measured=(0,), steady-state gain)"
    assert repr(LuenbergerObserver(s, poles=[0.5, 0.4])) == "LuenbergerObserver(nx=2, nu=1, measured=(0,))"


def _two_state(C2, A2=None):
    A2 = np.diag([1.0, 0.5]) if A2 is None else A2
    return rc.LinearSystem(A2, np.ones((2, 1)), C2, dt=1.0)


@pytest.mark.parametrize(("A2", "C2", "mode"), [
    (np.diag([1.5, 0.5]), [[0.0, 1.0]], "1.5"),   # an unstable mode that is not near +-1
    (np.diag([1.0, -1.0]), [[1.0, 0.0]], "-1"),   # -1 hidden, +1 seen: -1 is not a repeat of +1
    (np.diag([-1.0, 1.0]), [[0.0, 1.0]], "-1"),   # the same, eigenvalues in the other order
    (np.diag([1.0, 1.5]), [[1.0, 0.0]], "1.5"),   # 1.5 hidden, 1 seen: modes 0.5 apart are distinct
    (np.diag([1.5, 1.0]), [[0.0, 1.0]], "1.5"),
])
def test_every_unobservable_unstable_mode_is_found(A2, C2, mode):
    # PBH by hand: the hidden mode's eigenvector e_i has C e_i = 0, so rank [z I - A; C] < 2 there.
    sys = _two_state(C2, A2)
    hidden = [i for i in range(2) if np.asarray(C2)[0, i] == 0.0][0]
    assert np.allclose(np.asarray(C2) @ np.eye(2)[hidden], 0.0) and abs(A2[hidden, hidden]) >= 1.0
    with pytest.raises(InvalidParameterError, match=rf"z = {mode}\b"):
        SteadyStateKalmanFilter(sys, np.eye(2), 1.0)


def test_the_detectability_verdict_does_not_depend_on_the_output_units():
    # mode 1 is seen through 1e-10 against 1 (numerically unobservable, relative to the size of [A; C]);
    # measuring the outputs in units 1e6 times smaller must not change the verdict.
    C0 = np.array([[1e-10, 0.0], [0.0, 1.0]])
    for scale in (1.0, 1e6):
        with pytest.raises(InvalidParameterError, match=r"z = 1\b"):
            SteadyStateKalmanFilter(_two_state(scale * C0), np.eye(2), np.eye(2))
    SteadyStateKalmanFilter(_two_state(1e6 * np.array([[1e-3, 0.0], [0.0, 1.0]])), np.eye(2), np.eye(2))


@pytest.mark.parametrize("z", [1.0 + 5e-7, -1.0 - 5e-7])
def test_a_hidden_mode_just_outside_the_unit_circle_is_found(z):
    with pytest.raises(InvalidParameterError, match="not detectable"):
        SteadyStateKalmanFilter(_two_state([[0.0, 1.0]], np.diag([z, 0.5])), np.eye(2), 1.0)


def test_poles_are_checked_before_placement_and_the_message_names_them():
    for poles in ([0.1, 0.2], [0.1, 0.2, np.nan]):
        with pytest.raises(InvalidParameterError,
                           match=r"^The 'poles' parameter of LuenbergerObserver must hold nx=3 "):
            LuenbergerObserver(plant(), poles=poles)
    for poles in ([0.1, 0.2, 1.0], [0.1, 0.2, 1.5], [0.1, 0.2, -2.5]):
        with pytest.raises(InvalidParameterError,
                           match=r"^The 'poles' parameter of LuenbergerObserver must lie strictly inside"):
            LuenbergerObserver(plant(), poles=poles)


def test_complex_pole_pairs_are_placed_as_given():
    # a single output: each pole at most once, so a pair must be placed as complex, not as its real part twice
    sys = rc.LinearSystem([[0.9, 0.1], [0.0, 0.8]], [[1.0], [1.0]], [[1.0, 0.0]], dt=1.0)
    wanted = np.array([0.3 + 0.2j, 0.3 - 0.2j])
    obs = LuenbergerObserver(sys, poles=wanted)
    got = np.linalg.eigvals(sys.A - obs.L @ sys.C)  # independent of obs.poles
    assert_allclose(np.sort_complex(got), np.sort_complex(wanted), atol=1e-8)


def test_poles_are_read_as_a_flat_array():
    one = rc.LinearSystem([[0.9]], [[1.0]], [[1.0]], dt=1.0)
    assert_allclose(LuenbergerObserver(one, poles=0.5).L, [[0.4]], atol=1e-12)  # 0.9 - L = 0.5
    two = rc.LinearSystem(np.diag([0.9, 0.8]), np.ones((2, 1)), np.eye(2), dt=1.0)
    assert_allclose(np.sort(LuenbergerObserver(two, poles=[[0.1], [0.2]]).poles.real), [0.1, 0.2], atol=1e-8)


def test_luenberger_passes_a_given_covariance_through():
    obs = LuenbergerObserver(plant(), poles=[0.1, 0.2, 0.3])
    P = np.diag([1.0, 2.0, 3.0])
    filtered = obs.update(EstimatorState(np.zeros(3), P), [1.0, 2.0])
    assert filtered.P is not None and np.array_equal(filtered.P, P)
    assert np.array_equal(obs.predict(filtered, [0.5]).P, P)


def test_a_measurement_of_the_measured_outputs_only_is_in_the_order_of_measured():
    # with measured = (1, 0) and a y of two entries, y[0] is output 1: the filter must equal the one
    # with measured = (0, 1) given the same numbers swapped (the Kalman gain is unique, R permuted alike)
    Rd = np.diag([0.1, 0.05])
    swapped = KalmanFilter(plant(), Q, Rd[::-1, ::-1], measured=[1, 0])
    plain = KalmanFilter(plant(), Q, Rd, measured=[0, 1])
    a = swapped.update(swapped.initial_state(), [2.0, 1.0])
    b = plain.update(plain.initial_state(), [1.0, 2.0])
    assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
    assert not np.allclose(a.x, plain.update(plain.initial_state(), [2.0, 1.0]).x, atol=1e-3)


def test_bad_signals_name_the_observer_the_method_and_the_size():
    kf = KalmanFilter(plant(), Q, R[1:, 1:], measured=[1])
    state = kf.initial_state()
    with pytest.raises(DimensionError, match=r"^y of KalmanFilter\.update must have len\(measured\)=1 entries; got 3"):
        kf.update(state, [1.0, 1.0, 1.0])
    with pytest.raises(InvalidParameterError, match=r"^y of KalmanFilter\.update must not contain NaN"):
        kf.update(state, [1.0, np.nan])  # all ny outputs given, the measured one NaN
    with pytest.raises(InvalidParameterError, match=r"^y of KalmanFilter\.update must be numeric"):
        kf.update(state, "ab")
    with pytest.raises(DimensionError, match=r"^u of KalmanFilter\.predict must have nu=1 entries; got 2"):
        kf.predict(state, [1.0, 2.0])
    obs = LuenbergerObserver(plant(), poles=[0.1, 0.2, 0.3])
    with pytest.raises(DimensionError, match=r"^y of LuenbergerObserver\.update must have len\(measured\)=2"):
        obs.update(obs.initial_state(), [1.0, 2.0, 3.0])


def test_a_scalar_input_is_taken_only_by_a_single_input_model():
    kf = KalmanFilter(plant(), Q, R)
    state = kf.initial_state()
    # the same arithmetic once the input is a vector: 1e-12 leaves room for another kernel, not for another answer
    assert_allclose(kf.predict(state, 0.5).x, kf.predict(state, [0.5]).x, rtol=1e-12, atol=1e-12)
    two = rc.LinearSystem(A, np.hstack([B, B]), C, dt=0.1)
    kf2 = KalmanFilter(two, Q, R)
    with pytest.raises(DimensionError, match=r"^u of KalmanFilter\.predict must be a vector"):
        kf2.predict(kf2.initial_state(), 0.5)


def test_bad_constructor_arguments_name_the_observer():
    with pytest.raises(InvalidParameterError, match=r"^The 'system' parameter of KalmanFilter must be a LinearSystem"):
        KalmanFilter(A, Q, R)
    with pytest.raises(InvalidParameterError, match=r"^The 'measured' parameter of KalmanFilter has index 5"):
        KalmanFilter(plant(), Q, 1.0, measured=[5])
    with pytest.raises(DimensionError, match=r"^x0 of LuenbergerObserver must have nx=3 entries; got 2"):
        LuenbergerObserver(plant(), poles=[0.1, 0.2, 0.3], x0=[1.0, 2.0])
    with pytest.raises(InvalidParameterError, match=r"^x of EstimatorState must be numeric"):
        EstimatorState("ab")
    with pytest.raises(DimensionError, match=r"^P of EstimatorState must have shape \(nx, nx\) = \(2, 2\)"):
        EstimatorState([1.0, 2.0], np.eye(3))


@pytest.mark.parametrize("y", [[1.0 + 1.0j, 0.5], np.array([1.0 + 1.0j, 0.5]), [["a"], ["b"]], [[1.0], [1.0, 2.0]]])
def test_a_complex_or_malformed_measurement_is_refused_naming_y(y):
    # with one of two outputs measured, a full-length y used to be converted first: a complex list raised a
    # bare TypeError, a complex array lost its imaginary part, text raised a bare ValueError
    obs = LuenbergerObserver(plant(), poles=[0.1, 0.2, 0.3], measured=[0])
    with pytest.raises(InvalidParameterError, match=r"\by\b.*LuenbergerObserver\.update"):
        obs.update(obs.initial_state(), y)
