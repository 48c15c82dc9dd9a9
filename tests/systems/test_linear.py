"""Tests of recede.systems.LinearSystem: construction, ZOH, transfer functions, augmentations."""

from __future__ import annotations

import copy
import pickle
import re
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from recede.errors import DimensionError, InvalidParameterError, RecedeError, UnknownParameterError
from recede.systems import LinearSystem


def _random_system(rng: np.random.Generator, nx: int = 3, nu: int = 2, ny: int = 2, nv: int = 1) -> LinearSystem:
    return LinearSystem(
        rng.normal(size=(nx, nx)) / nx,
        rng.normal(size=(nx, nu)),
        rng.normal(size=(ny, nx)),
        rng.normal(size=(ny, nu)),
        dt=0.1,
        Bv=rng.normal(size=(nx, nv)),
        Dv=rng.normal(size=(ny, nv)),
    )


def _markov(A: np.ndarray, B: np.ndarray, C: np.ndarray, count: int) -> np.ndarray:
    return np.array([(C @ np.linalg.matrix_power(A, k) @ B).ravel() for k in range(count)])


# --- construction --------------------------------------------------------------------------------


def test_defaults_and_dimensions() -> None:
    sys = LinearSystem([[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]], dt=0.1)
    assert (sys.nx, sys.nu, sys.ny, sys.nv) == (2, 1, 2, 0)
    assert_array_equal(sys.C, np.eye(2))
    assert_array_equal(sys.D, np.zeros((2, 1)))
    assert sys.Bv.shape == (2, 0) and sys.Dv.shape == (2, 0)
    assert sys.dt == 0.1 and isinstance(sys.dt, float)
    assert sys.A.dtype == np.float64
    assert sys.names == {"x": ("x1", "x2"), "u": ("u1",), "y": ("y1", "y2"), "v": ()}


def test_one_of_bv_dv_fills_the_other_with_zeros() -> None:
    sys = LinearSystem(np.eye(2), np.ones((2, 1)), [[1.0, 0.0]], dt=1.0, Bv=[[1.0, 2.0], [3.0, 4.0]])
    assert sys.nv == 2
    assert_array_equal(sys.Dv, np.zeros((1, 2)))
    sys = LinearSystem(np.eye(2), np.ones((2, 1)), [[1.0, 0.0]], dt=1.0, Dv=[[5.0]])
    assert sys.nv == 1
    assert_array_equal(sys.Bv, np.zeros((2, 1)))


def test_names_are_stored_as_tuples_and_cannot_be_changed_through_the_property() -> None:
    sys = LinearSystem(np.eye(2), np.ones((2, 1)), [[1.0, 0.0]], dt=1.0, names={"x": ["pos", "vel"], "u": ("f",)})
    assert sys.names == {"x": ("pos", "vel"), "u": ("f",), "y": ("y1",), "v": ()}
    sys.names["x"] = ("a", "b")
    assert sys.names["x"] == ("pos", "vel")


def test_immutability() -> None:
    A = np.array([[0.5]])
    sys = LinearSystem(A, [[1.0]], dt=1.0)
    A[0, 0] = 7.0  # the system holds a copy
    assert sys.A[0, 0] == 0.5
    for name in ("A", "B", "C", "D", "Bv", "Dv"):
        assert not getattr(sys, name).flags.writeable
    with pytest.raises(ValueError):
        sys.A[0, 0] = 2.0
    with pytest.raises(AttributeError, match="immutable"):
        sys.dt = 2.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        sys.colour = "red"  # type: ignore[attr-defined]
    with pytest.raises(AttributeError):
        del sys.A
    assert not hasattr(sys, "__dict__")


def test_pickle_and_copy_round_trip_keep_arrays_read_only() -> None:
    sys = _random_system(np.random.default_rng(0))
    for clone in (pickle.loads(pickle.dumps(sys)), copy.deepcopy(sys)):
        for name in ("A", "B", "C", "D", "Bv", "Dv"):
            assert_array_equal(getattr(clone, name), getattr(sys, name))
            assert not getattr(clone, name).flags.writeable
        assert clone.names == sys.names and clone.dt == sys.dt


def test_repr_summarises_dimensions() -> None:
    sys = _random_system(np.random.default_rng(1))
    text = repr(sys)
    assert text.startswith("LinearSystem(")
    for part in ("nx=3", "nu=2", "ny=2", "nv=1", "dt=0.1"):
        assert part in text


def test_is_stable() -> None:
    assert LinearSystem([[0.5]], [[1.0]], dt=1.0).is_stable()
    assert not LinearSystem([[1.0]], [[1.0]], dt=1.0).is_stable()


# --- step and output -----------------------------------------------------------------------------


def test_step_and_output_formulas() -> None:
    rng = np.random.default_rng(2)
    sys = _random_system(rng)
    x, u, w, v = rng.normal(size=3), rng.normal(size=2), rng.normal(size=3), rng.normal(size=1)
    assert_allclose(sys.step(x, u), sys.A @ x + sys.B @ u)
    assert_allclose(sys.step(x, u, w=w, v=v), sys.A @ x + sys.B @ u + sys.Bv @ v + w)
    assert_allclose(sys.output(x), sys.C @ x)
    assert_allclose(sys.output(x, u, v), sys.C @ x + sys.D @ u + sys.Dv @ v)


def test_scalar_input_for_single_input_systems() -> None:
    sys = LinearSystem([[1.0, 1.0], [0.0, 1.0]], [[0.5], [1.0]], dt=1.0)
    assert_allclose(sys.step([1.0, 2.0], 2.0), [4.0, 4.0])
    assert_allclose(LinearSystem([[0.5]], [[1.0]], dt=1.0).step(2.0, 1.0), [2.0])


def test_step_does_not_modify_its_arguments() -> None:
    sys = LinearSystem([[1.0]], [[1.0]], dt=1.0)
    x = np.array([1.0])
    sys.step(x, [1.0], w=[1.0])
    assert x[0] == 1.0


# --- zero-order hold -----------------------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.01, 0.1, 0.7, 2.0])
def test_zoh_double_integrator_closed_form(dt: float) -> None:
    sys = LinearSystem.from_continuous([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], dt=dt)
    assert_allclose(sys.A, [[1.0, dt], [0.0, 1.0]], atol=1e-14)
    assert_allclose(sys.B, [[dt**2 / 2], [dt]], atol=1e-14)
    assert_array_equal(sys.C, [[1.0, 0.0]])
    assert sys.dt == dt


def test_zoh_first_order_closed_form_and_disturbance_input() -> None:
    a, b, dt = -2.0, 3.0, 0.3
    sys = LinearSystem.from_continuous([[a]], [[b]], dt=dt, Bv=[[b, 2 * b]], Dv=[[0.0, 1.0]])
    assert_allclose(sys.A, [[np.exp(a * dt)]], rtol=1e-13)
    expected_b = (np.exp(a * dt) - 1.0) / a * b
    assert_allclose(sys.B, [[expected_b]], rtol=1e-13)
    assert_allclose(sys.Bv, [[expected_b, 2 * expected_b]], rtol=1e-13)
    assert_array_equal(sys.Dv, [[0.0, 1.0]])


def test_zoh_matches_python_control_c2d() -> None:
    control = pytest.importorskip("control")
    rng = np.random.default_rng(3)
    A, B, C, D = rng.normal(size=(4, 4)), rng.normal(size=(4, 2)), rng.normal(size=(3, 4)), rng.normal(size=(3, 2))
    ours = LinearSystem.from_continuous(A, B, C, D, dt=0.25)
    theirs = control.c2d(control.ss(A, B, C, D), 0.25, method="zoh")
    for name in ("A", "B", "C", "D"):
        assert_allclose(getattr(ours, name), np.asarray(getattr(theirs, name)), rtol=1e-10, atol=1e-12)


def test_zoh_overflow_is_reported() -> None:
    with pytest.raises(InvalidParameterError, match="overflow"):
        LinearSystem.from_continuous([[1e3]], [[1.0]], dt=10.0)


# --- transfer functions --------------------------------------------------------------------------


def test_tracking_example_of_the_notes() -> None:
    """G(s) = 1/(s^2 + 0.4 s + 1) at Ts = 0.5 s; the notes print a 4-digit realisation."""
    sys = LinearSystem.from_transfer_function([1.0], [1.0, 0.4, 1.0], 0.5)
    notes_A = np.array([[1.597, -0.4094], [2.0, 0.0]])
    notes_B = np.array([[0.5], [0.0]])
    notes_C = np.array([[0.2294, 0.1072]])
    assert (sys.nx, sys.nu, sys.ny, sys.dt) == (2, 1, 1, 0.5)
    assert_allclose(_markov(sys.A, sys.B, sys.C, 6), _markov(notes_A, notes_B, notes_C, 6), atol=1e-3)
    assert_allclose(np.sort_complex(np.linalg.eigvals(sys.A)), np.sort_complex(np.linalg.eigvals(notes_A)), atol=1e-3)
    dc_gain = sys.C @ np.linalg.solve(np.eye(2) - sys.A, sys.B)  # ZOH keeps G(0) = 1
    assert_allclose(dc_gain, [[1.0]], rtol=1e-12)
    assert_array_equal(sys.D, [[0.0]])


def test_discrete_transfer_function_impulse_response() -> None:
    sys = LinearSystem.from_transfer_function([0.5], [1.0, -0.8], 0.2, domain="z")
    assert sys.dt == 0.2
    assert_allclose(_markov(sys.A, sys.B, sys.C, 5).ravel(), 0.5 * 0.8 ** np.arange(5))
    biproper = LinearSystem.from_transfer_function([2.0, 1.0], [1.0, -0.5], 1.0, domain="z")
    assert_allclose(biproper.D, [[2.0]])  # H(inf) = 2


def test_transfer_function_leading_zeros_and_scalar_numerator() -> None:
    a = LinearSystem.from_transfer_function(1, [1.0, 2.0], 0.1)
    b = LinearSystem.from_transfer_function([0.0, 1.0], [0.0, 1.0, 2.0], 0.1)
    assert_allclose(a.A, b.A)
    assert_allclose(a.B, b.B)
    assert_allclose(a.C, b.C)
    zero = LinearSystem.from_transfer_function([0.0], [1.0, 2.0], 0.1)
    assert_array_equal(zero.C, [[0.0]])


# --- python-control ------------------------------------------------------------------------------


def test_from_control_duck_typed_without_python_control() -> None:
    fake = SimpleNamespace(A=[[0.9]], B=[[1.0]], C=[[2.0]], D=[[0.0]], dt=0.5)
    sys = LinearSystem.from_control(fake)
    assert sys.dt == 0.5 and sys.C[0, 0] == 2.0
    fake.dt = 0
    assert_allclose(LinearSystem.from_control(fake, dt=0.1).A, [[np.exp(0.09)]])


def test_from_control_state_space() -> None:
    control = pytest.importorskip("control")
    A, B, C = [[0.0, 1.0], [-2.0, -0.3]], [[0.0], [1.0]], [[1.0, 0.0]]
    continuous = LinearSystem.from_control(control.ss(A, B, C, 0), dt=0.05)
    reference = LinearSystem.from_continuous(A, B, C, dt=0.05)
    assert_allclose(continuous.A, reference.A)
    assert_allclose(continuous.B, reference.B)
    discrete = LinearSystem.from_control(control.ss(reference.A, reference.B, C, 0, 0.05))
    assert discrete.dt == 0.05
    assert_allclose(discrete.A, reference.A)
    assert LinearSystem.from_control(control.ss(reference.A, reference.B, C, 0, 0.05), dt=0.05).dt == 0.05
    unspecified = LinearSystem.from_control(control.ss(reference.A, reference.B, C, 0, True), dt=0.2)
    assert unspecified.dt == 0.2
    with pytest.raises(InvalidParameterError, match="continuous-time.*pass dt"):
        LinearSystem.from_control(control.ss(A, B, C, 0))
    with pytest.raises(InvalidParameterError, match="unspecified sample time.*pass dt"):
        LinearSystem.from_control(control.ss(reference.A, reference.B, C, 0, True))
    with pytest.raises(InvalidParameterError, match="'dt' parameter.*differs"):
        LinearSystem.from_control(control.ss(reference.A, reference.B, C, 0, 0.05), dt=0.1)
    # a transfer function is now read too (tests/systems/test_control_interop.py); continuous needs dt
    with pytest.raises(InvalidParameterError, match="continuous-time.*pass dt"):
        LinearSystem.from_control(control.tf([1.0], [1.0, 1.0]))


# --- augmentations -------------------------------------------------------------------------------


@pytest.mark.parametrize("steps", [1, 2, 4])
def test_input_delay_simulation_equals_delayed_input(steps: int) -> None:
    rng = np.random.default_rng(10 + steps)
    sys = _random_system(rng)
    aug = sys.with_input_delay(steps)
    assert (aug.nx, aug.nu, aug.ny, aug.nv) == (sys.nx + steps * sys.nu, sys.nu, sys.ny, sys.nv)
    T = 12
    u, v, w = rng.normal(size=(T, sys.nu)), rng.normal(size=(T, sys.nv)), rng.normal(size=(T, sys.nx))
    u_past = rng.normal(size=(steps, sys.nu))  # u(-steps), ..., u(-1): the initial queue
    x = rng.normal(size=sys.nx)
    z = np.concatenate([x, u_past.ravel()])
    delayed = np.vstack([u_past, u])  # delayed[t] = u(t - steps)
    for t in range(T):
        assert_allclose(aug.output(z, u[t], v[t]), sys.output(x, delayed[t], v[t]), atol=1e-12)
        x = sys.step(x, delayed[t], w=w[t], v=v[t])
        z = aug.step(z, u[t], w=np.concatenate([w[t], np.zeros(steps * sys.nu)]), v=v[t])
        assert_allclose(z[: sys.nx], x, atol=1e-12)
        assert_allclose(z[sys.nx :].reshape(steps, sys.nu), delayed[t + 1 : t + 1 + steps], atol=1e-12)


def test_input_delay_layout_and_names() -> None:
    sys = LinearSystem(np.eye(2), np.ones((2, 2)), dt=1.0, names={"u": ("a", "b")})
    aug = sys.with_input_delay(2)
    assert aug.names["x"] == ("x1", "x2", "a(t-2)", "b(t-2)", "a(t-1)", "b(t-1)")
    assert aug.names["u"] == ("a", "b")
    assert_array_equal(aug.B[-2:], np.eye(2))
    assert_array_equal(aug.B[:-2], 0.0)
    assert_array_equal(aug.A[:2, 2:4], sys.B)  # the oldest queued input drives x


def test_zero_delay_is_an_equal_copy() -> None:
    sys = _random_system(np.random.default_rng(4))
    same = sys.with_input_delay(0)
    assert same is not sys
    for name in ("A", "B", "C", "D", "Bv", "Dv"):
        assert_array_equal(getattr(same, name), getattr(sys, name))
    assert same.names == sys.names and same.dt == sys.dt


def test_input_increments_simulation_equals_accumulated_input() -> None:
    rng = np.random.default_rng(5)
    sys = _random_system(rng)
    inc = sys.with_input_increments()
    assert (inc.nx, inc.nu, inc.ny) == (sys.nx + sys.nu, sys.nu, sys.ny)
    assert inc.names["u"] == ("du1", "du2")
    assert inc.names["x"][sys.nx :] == ("u1(t-1)", "u2(t-1)")
    T = 10
    du, v = rng.normal(size=(T, sys.nu)), rng.normal(size=(T, sys.nv))
    u_prev, x = rng.normal(size=sys.nu), rng.normal(size=sys.nx)
    z = np.concatenate([x, u_prev])
    for t in range(T):
        u = u_prev + du[t]
        assert_allclose(inc.output(z, du[t], v[t]), sys.output(x, u, v[t]), atol=1e-12)
        x, u_prev = sys.step(x, u, v=v[t]), u
        z = inc.step(z, du[t], v=v[t])
        assert_allclose(z, np.concatenate([x, u_prev]), atol=1e-12)


def test_delay_then_increments_compose() -> None:
    sys = LinearSystem([[0.9]], [[1.0]], [[1.0]], dt=1.0)
    both = sys.with_input_delay(1).with_input_increments()
    # the queued u(t-1) and the increment state u(t-1) are the same signal, and are named alike
    assert both.nx == 3 and both.names["x"] == ("x1", "u1(t-1)", "u1(t-1)")
    z, x, u_prev = np.array([0.5, 0.2, 0.2]), np.array([0.5]), 0.2
    for du in (1.0, -0.5, 0.25):
        z, x, u_prev = both.step(z, du), sys.step(x, u_prev), u_prev + du
        assert_allclose(z, [x[0], u_prev, u_prev])


# --- bad inputs ----------------------------------------------------------------------------------

_A, _B = np.eye(2), np.ones((2, 1))
_SYS = LinearSystem(_A, _B, dt=1.0)

BAD_INPUTS = [
    (lambda: LinearSystem(_A, np.ones((3, 1)), dt=1.0), DimensionError,
     re.escape("B of LinearSystem must have shape (nx, nu) = (2, any); got shape (3, 1).")),
    (lambda: LinearSystem(np.ones((2, 3)), _B, dt=1.0), DimensionError, r"A of LinearSystem .*\(nx, nx\)"),
    (lambda: LinearSystem(_A, _B, np.ones((1, 3)), dt=1.0), DimensionError, r"C of LinearSystem .*\(ny, nx\)"),
    (lambda: LinearSystem(_A, _B, D=np.ones((2, 2)), dt=1.0), DimensionError, r"D of LinearSystem .*\(ny, nu\)"),
    (lambda: LinearSystem(_A, _B, dt=1.0, Bv=np.ones((3, 1))), DimensionError, r"Bv of LinearSystem .*\(nx, nv\)"),
    (lambda: LinearSystem(_A, _B, dt=1.0, Bv=np.ones((2, 1)), Dv=np.ones((2, 2))), DimensionError,
     r"Dv of LinearSystem .*\(ny, nv\) = \(2, 1\)"),
    (lambda: LinearSystem(np.ones((2, 2, 2)), _B, dt=1.0), DimensionError, "A of LinearSystem must be a matrix"),
    (lambda: LinearSystem(_A, np.zeros((2, 0)), dt=1.0), InvalidParameterError, r"B of LinearSystem .*nu >= 1"),
    (lambda: LinearSystem([[np.nan, 0], [0, 1]], _B, dt=1.0), InvalidParameterError, "A of LinearSystem .*NaN"),
    (lambda: LinearSystem(_A, [[np.inf], [0]], dt=1.0), InvalidParameterError, "B of LinearSystem .*infinite"),
    (lambda: LinearSystem("A", _B, dt=1.0), InvalidParameterError, "A of LinearSystem must be numeric"),
    (lambda: LinearSystem(_A, _B, dt=0.0), InvalidParameterError, "'dt' parameter of LinearSystem .*> 0"),
    (lambda: LinearSystem(_A, _B, dt=-1.0), InvalidParameterError, "'dt' parameter"),
    (lambda: LinearSystem(_A, _B, dt=np.nan), InvalidParameterError, "'dt' parameter"),
    (lambda: LinearSystem(_A, _B, dt="0.1"), InvalidParameterError, "'dt' parameter"),
    (lambda: LinearSystem(_A, _B, dt=1.0, sample_time=1.0), UnknownParameterError, "'sample_time'"),
    (lambda: LinearSystem(_A, _B, dt=1.0, names={"z": ["a"]}), InvalidParameterError, "names of LinearSystem .*'z'"),
    (lambda: LinearSystem(_A, _B, dt=1.0, names={"x": ["a"]}), InvalidParameterError, r"names\['x'\] .*nx=2"),
    (lambda: LinearSystem(_A, _B, dt=1.0, names={"u": "u"}), InvalidParameterError, r"names\['u'\] .*sequence of str"),
    (lambda: LinearSystem(_A, _B, dt=1.0, names={"u": [1]}), InvalidParameterError, r"names\['u'\] .*only str"),
    (lambda: LinearSystem(_A, _B, dt=1.0, names=["x1", "x2"]), InvalidParameterError, "names of .*mapping"),
    (lambda: LinearSystem.from_continuous(_A, _B, dt=0.0), InvalidParameterError, "'dt' parameter of .*continuous"),
    (lambda: LinearSystem.from_continuous(_A, np.ones((3, 1)), dt=0.1), DimensionError,
     r"B of LinearSystem.from_continuous must have shape"),
    (lambda: LinearSystem.from_continuous(_A, _B, dt=0.1, method="tustin"), UnknownParameterError, "'method'"),
    (lambda: LinearSystem.from_transfer_function([1, 2, 3], [1, 1], 0.1), InvalidParameterError,
     r"improper: numerator degree 2 > denominator degree 1"),
    (lambda: LinearSystem.from_transfer_function([1], [2], 0.1), InvalidParameterError, "static gain"),
    (lambda: LinearSystem.from_transfer_function([1], [0, 0], 0.1), InvalidParameterError, "den of .*nonzero"),
    (lambda: LinearSystem.from_transfer_function([1], [1, 1], 0.1, domain="w"), InvalidParameterError,
     "'domain' parameter"),
    (lambda: LinearSystem.from_transfer_function([1], [1, 1], -0.1), InvalidParameterError, "'dt' parameter"),
    (lambda: LinearSystem.from_transfer_function([1, np.nan], [1, 1], 0.1), InvalidParameterError, "num of .*NaN"),
    (lambda: LinearSystem.from_transfer_function([[1, 2], [3, 4]], [1, 1], 0.1), DimensionError, "num of .*vector"),
    (lambda: LinearSystem.from_control("not a system"), InvalidParameterError, "sys of LinearSystem.from_control"),
    (lambda: LinearSystem.from_control(SimpleNamespace(A=1, B=1, C=1, D=0, dt=None)), InvalidParameterError,
     "unspecified timebase"),
    (lambda: LinearSystem.from_control(SimpleNamespace(A=1, B=1, C=1, D=0, dt=0), dt=0.0), InvalidParameterError,
     "'dt' parameter"),
    (lambda: _SYS.with_input_delay(1.5), InvalidParameterError, "'steps' parameter .*int >= 0"),
    (lambda: _SYS.with_input_delay(-1), InvalidParameterError, "'steps' parameter"),
    (lambda: _SYS.with_input_delay(True), InvalidParameterError, "'steps' parameter"),
    (lambda: _SYS.with_input_delay("2"), InvalidParameterError, "'steps' parameter"),
    (lambda: _SYS.with_input_delay(steps=1, extra=2), UnknownParameterError, "'extra'"),
    (lambda: _SYS.step([1.0, 2.0, 3.0], [0.0]), DimensionError, "x of LinearSystem.step must have nx=2 entries"),
    (lambda: _SYS.step([1.0, 2.0], [0.0, 1.0]), DimensionError, "u of LinearSystem.step must have nu=1"),
    (lambda: _SYS.step([1.0, np.nan], [0.0]), InvalidParameterError, "x of LinearSystem.step .*NaN"),
    (lambda: _SYS.step([1.0, 2.0], [np.inf]), InvalidParameterError, "u of LinearSystem.step .*infinite"),
    (lambda: _SYS.step([1.0, 2.0], [0.0], w=[1.0]), DimensionError, "w of LinearSystem.step"),
    (lambda: _SYS.step([1.0, 2.0], [0.0], v=[1.0]), DimensionError, "v of LinearSystem.step"),
    (lambda: _SYS.step(1.0, [0.0]), DimensionError, "x of LinearSystem.step must be a vector"),
    (lambda: _SYS.step([1.0, 2.0], [0.0], d=[1.0]), UnknownParameterError, "'d'"),
    (lambda: _SYS.output([1.0]), DimensionError, "x of LinearSystem.output"),
    (lambda: _SYS.output([1.0, 2.0], [1.0, 2.0]), DimensionError, "u of LinearSystem.output"),
]


@pytest.mark.parametrize(("make", "error", "match"), BAD_INPUTS)
def test_bad_inputs_raise_named_errors(make: object, error: type[RecedeError], match: str) -> None:
    assert issubclass(error, RecedeError)
    with pytest.raises(error, match=match):
        make()  # type: ignore[operator]
