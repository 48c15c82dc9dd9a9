"""Tests of recede.systems._control_interop: python-control models in (from_control, as_linear_system) and out
(to_control), names, and python-control models accepted wherever a LinearSystem is taken."""

from __future__ import annotations

import pickle
import sys as python_sys
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose

import recede as rc
from recede.errors import BackendNotInstalledError, InvalidParameterError
from recede.systems import LinearSystem, as_linear_system, is_control_model

control = pytest.importorskip("control")

_A = [[0.0, 1.0], [-2.0, -0.3]]
_B = [[0.0], [1.0]]
_C = [[1.0, 0.0]]


def _run(system: LinearSystem, U: np.ndarray) -> np.ndarray:
    """Outputs of repeated step/output from rest."""
    x, Y = np.zeros(system.nx), []
    for u in U:
        Y.append(system.output(x, u))
        x = system.step(x, u)
    return np.array(Y)


def _markov(system: LinearSystem, count: int) -> np.ndarray:
    return np.array([system.D] + [system.C @ np.linalg.matrix_power(system.A, k) @ system.B for k in range(count)])


# --- reading: state space and names ------------------------------------------------------------------------


def test_names_given_to_python_control_are_kept_and_generated_ones_mapped() -> None:
    named = control.ss(_A, _B, _C, 0, inputs=["F"], states=["p", "v"], outputs=["pos"])
    system = LinearSystem.from_control(named, dt=0.05)
    assert system.names == {"x": ("p", "v"), "u": ("F",), "y": ("pos",), "v": ()}
    generated = control.ss(np.diag([0.1, 0.2, 0.3, 0.4]), np.ones((4, 2)), np.eye(2, 4), 0, 0.1)
    assert generated.state_labels[3] == "x[3]" and generated.output_labels[1] == "y[1]"
    assert LinearSystem.from_control(generated).names == {
        "x": ("x1", "x2", "x3", "x4"), "u": ("u1", "u2"), "y": ("y1", "y2"), "v": ()}
    # names= overrides per key, the others stay as read
    assert LinearSystem.from_control(named, dt=0.05, names={"u": ["force"]}).names["u"] == ("force",)
    assert LinearSystem.from_control(named, dt=0.05, names={"u": ["force"]}).names["x"] == ("p", "v")


def test_transfer_function_siso_equals_from_transfer_function() -> None:
    G = control.tf([2.0, 1.0], [1.0, 3.0, 2.0], inputs=["F"], outputs=["p"])
    system = LinearSystem.from_control(G, dt=0.1)
    reference = LinearSystem.from_transfer_function([2.0, 1.0], [1.0, 3.0, 2.0], 0.1)
    assert system.nx == 2 and system.names["u"] == ("F",) and system.names["y"] == ("p",)
    assert_allclose(_markov(system, 10), _markov(reference, 10), rtol=1e-10, atol=1e-14)


def test_continuous_mimo_transfer_function_equals_the_sampled_state_space() -> None:
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3)) - 2.0 * np.eye(3)
    B, C, D = rng.normal(size=(3, 2)), rng.normal(size=(2, 3)), rng.normal(size=(2, 2))
    G = control.tf(control.ss(A, B, C, D))  # per-column denominators: 12 states before reduction
    system = LinearSystem.from_control(G, dt=0.1)
    reference = LinearSystem.from_continuous(A, B, C, D, dt=0.1)
    assert system.nx == 3  # the McMillan degree
    assert_allclose(_markov(system, 12), _markov(reference, 12), rtol=1e-8, atol=1e-10)


def test_tf_round_trip_matches_python_controls_forced_response() -> None:
    # the check: tf -> recede -> simulate -> to_control -> python-control, against python-control's own
    # forced_response of the tf (MIMO by superposition of its SISO entries: python-control needs slycot to
    # convert a MIMO tf)
    dt, steps = 0.1, 40
    G = control.tf([[[1.0, 0.2], [1.0]], [[0.5], [1.0, -0.1]]],
                   [[[1.0, -0.5], [1.0, -0.8, 0.1]], [[1.0, 0.3], [1.0, -0.2]]], dt,
                   inputs=["F", "T"], outputs=["p", "q"])
    T = np.arange(steps) * dt
    U = np.random.default_rng(4).normal(size=(steps, 2))
    reference = np.array([sum(control.forced_response(G[i, j], T, U[:, j]).outputs for j in range(2))
                          for i in range(2)]).T
    system = LinearSystem.from_control(G)
    assert system.names["u"] == ("F", "T") and system.names["y"] == ("p", "q")
    assert_allclose(_run(system, U), reference, rtol=0.0, atol=1e-9)
    back = system.to_control()
    assert isinstance(back, control.StateSpace) and back.dt == dt
    assert list(back.input_labels) == ["F", "T"] and list(back.output_labels) == ["p", "q"]
    assert_allclose(control.forced_response(back, T, U.T).outputs.T, reference, rtol=0.0, atol=1e-9)
    siso = control.tf([1.0, 0.5], [1.0, -1.2, 0.5], dt, inputs=["F"], outputs=["p"])
    again = LinearSystem.from_control(siso).to_control()
    assert_allclose(control.forced_response(again, T, U[:, 0]).outputs,
                    control.forced_response(siso, T, U[:, 0]).outputs, rtol=0.0, atol=1e-9)
    assert list(again.input_labels) == ["F"] and list(again.output_labels) == ["p"]


def test_to_control_round_trip_and_measured_disturbances() -> None:
    system = LinearSystem([[0.9, 0.1], [0.0, 0.8]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.5]], dt=0.2,
                          Bv=[[1.0], [0.0]], Dv=[[0.3]], names={"x": ["p", "v"], "u": ["F"], "y": ["pos"], "v": ["w"]})
    sys = system.to_control()
    assert_allclose(sys.B, np.hstack([system.B, system.Bv]))
    assert_allclose(sys.D, np.hstack([system.D, system.Dv]))
    assert list(sys.input_labels) == ["F", "w"] and list(sys.state_labels) == ["p", "v"] and sys.dt == 0.2
    back = LinearSystem.from_control(sys)
    assert back.names == {"x": ("p", "v"), "u": ("F", "w"), "y": ("pos",), "v": ()}
    assert_allclose(back.A, system.A)


def test_to_control_without_python_control(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(python_sys.modules, "control", None)
    with pytest.raises(BackendNotInstalledError, match="to_control needs python-control"):
        LinearSystem([[0.5]], [[1.0]], dt=1.0).to_control()


def test_transfer_function_read_by_duck_typing() -> None:
    fake = SimpleNamespace(num=[[np.array([1.0])]], den=[[np.array([1.0, -0.5])]], dt=0.5)
    system = LinearSystem.from_control(fake)
    assert system.dt == 0.5 and system.nx == 1
    assert_allclose(_markov(system, 4)[1:, 0, 0], 0.5 ** np.arange(4))
    assert system.names["u"] == ("u1",)


def test_from_control_delays_for_a_continuous_sys() -> None:
    sys = control.ss(_A, _B, _C, 0, inputs=["F"])
    system = LinearSystem.from_control(sys, dt=0.05, input_delay=0.13, output_delay=0.02)
    reference = LinearSystem.from_continuous(_A, _B, _C, dt=0.05, input_delay=0.13, output_delay=0.02,
                                             names={"u": ["F"]})
    assert_allclose(system.A, reference.A)
    assert system.names == reference.names
    with pytest.raises(InvalidParameterError, match="continuous-time sys exactly; this sys is discrete"):
        LinearSystem.from_control(control.ss([[0.5]], [[1.0]], [[1.0]], 0, 0.1), input_delay=0.1)


@pytest.mark.parametrize(("make", "message"), [
    (lambda: control.tf([1.0, 2.0, 3.0], [1.0, 1.0], 0.1), "improper in entry"),
    (lambda: control.tf([2.0], [1.0], 0.1), "static gain"),
    (lambda: control.tf([1.0], [1.0, 1.0], None), "unspecified timebase"),
    (lambda: SimpleNamespace(num="1", den="s+1", dt=0.1), "TransferFunction whose num and den"),
    (lambda: object(), "StateSpace .* or TransferFunction"),
])
def test_from_control_refusals(make, message: str) -> None:
    with pytest.raises(InvalidParameterError, match=message):
        LinearSystem.from_control(make())


# --- as_linear_system and the entry points that take a model --------------------------------------------------


def test_as_linear_system() -> None:
    system = LinearSystem.from_continuous(_A, _B, _C, dt=0.1)
    assert as_linear_system(system, "model", "X") is system
    converted = as_linear_system(control.ss(system.A, system.B, system.C, 0, 0.1), "model", "X")
    assert isinstance(converted, LinearSystem) and converted.dt == 0.1
    assert_allclose(converted.A, system.A)
    assert is_control_model(control.tf([1], [1, 1])) and not is_control_model(system)
    with pytest.raises(InvalidParameterError, match=r"'model' parameter of X is a continuous-time python-control "
                                                     r"model.*LinearSystem.from_control\(sys, dt=\.\.\.\)"):
        as_linear_system(control.tf([1], [1, 1]), "model", "X")
    with pytest.raises(InvalidParameterError, match="unspecified sample time"):
        as_linear_system(control.ss(system.A, system.B, system.C, 0, True), "model", "X")
    with pytest.raises(InvalidParameterError, match="'plant' parameter of Y must be a LinearSystem"):
        as_linear_system("plant", "plant", "Y")


def test_linear_mpc_on_a_python_control_model_gives_the_same_moves() -> None:
    system = LinearSystem.from_continuous(_A, _B, _C, dt=0.1, names={"u": ["F"]})
    sys = control.ss(system.A, system.B, system.C, 0, 0.1, inputs=["F"])
    kwargs = dict(weights=rc.Weights(y=10.0, u=0.1, du=0.01), constraints=rc.Constraints(u=(-2.0, 2.0)))
    ours, theirs = rc.LinearMPC(system, 12, **kwargs), rc.LinearMPC(sys, 12, **kwargs)
    for x, r in (([1.0, 0.5], [0.3]), ([-2.0, 1.0], [0.0]), ([0.2, -0.1], [1.0])):
        a, b = ours.solve(x, r=r), theirs.solve(x, r=r)
        assert a.ok and b.ok
        assert_allclose(b.U, a.U, rtol=1e-12, atol=1e-12)
    assert isinstance(theirs.model, LinearSystem) and theirs.signals.names["u"] == ("F",)
    # the recorded argument is the LinearSystem read (a python-control StateSpace does not pickle)
    copy = pickle.loads(pickle.dumps(theirs))
    assert_allclose(copy.solve([1.0, 0.5], r=[0.3]).U, ours.solve([1.0, 0.5], r=[0.3]).U, rtol=1e-12, atol=1e-12)
    assert isinstance(theirs.replace(horizon=5).model, LinearSystem)
    with pytest.raises(InvalidParameterError, match="'model' parameter of LinearMPC is a continuous-time"):
        rc.LinearMPC(control.ss(_A, _B, _C, 0), 10)


def test_other_entry_points_take_a_python_control_model() -> None:
    system = LinearSystem.from_continuous(_A, _B, _C, dt=0.1)
    sys = control.ss(system.A, system.B, system.C, 0, 0.1)
    weights = rc.Weights(y=1.0, u=0.1)
    for cls in (rc.OffsetFreeMPC, rc.IntegralMPC):
        assert isinstance(cls(sys, 8, weights=weights).model, LinearSystem)
    kf = rc.estimation.KalmanFilter(sys, np.eye(2), np.eye(1))
    assert isinstance(pickle.loads(pickle.dumps(kf)).system, LinearSystem)
    response = rc.mpc.frequency_response(sys, omega=[0.5, 1.0])
    assert_allclose(response.response, rc.mpc.frequency_response(system, omega=[0.5, 1.0]).response)
    assert_allclose(rc.systems.scale(sys, x=[2.0, 1.0]).system.A, rc.systems.scale(system, x=[2.0, 1.0]).system.A)
    mpc = rc.LinearMPC(system, 8, weights=weights)
    a = rc.simulate(sys, mpc, [1.0, 0.0], steps=5)
    b = rc.simulate(system, mpc.replace(), [1.0, 0.0], steps=5)
    assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
