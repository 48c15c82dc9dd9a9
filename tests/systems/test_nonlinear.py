"""NonlinearSystem: discretisation against closed forms, Jacobians against finite differences, errors."""

import pickle
import warnings

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, RecedeWarning, UnknownParameterError
from recede.systems import NonlinearSystem

A_C = np.array([[0.0, 1.0], [-2.0, -0.3]])
B_C = np.array([[0.0], [1.0]])


def linear_field(x, u):
    return A_C @ x + B_C @ u


def pendulum(x, u):
    return np.array([x[1], -9.81 * np.sin(x[0]) - 0.1 * x[1] + u[0]])


def branching(x, u):  # cannot be traced: a Python branch on a value
    if x[0] > 0:
        return np.array([x[1], -np.sin(x[0]) + u[0]])
    return np.array([x[1], -np.sin(x[0]) + u[0]])


def identity_function():
    x = ca.SX.sym("x", 2)
    return ca.Function("f", [x], [x])


def central_differences(fun, x, h=1e-6):
    return np.column_stack([(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(x.size)])


def zoh(dt):
    block = np.zeros((3, 3))
    block[:2, :2], block[:2, 2:] = A_C, B_C
    E = scipy.linalg.expm(block * dt)
    return E[:2, :2], E[:2, 2:]


def test_rk4_and_collocation_match_the_exact_discretisation_of_a_linear_system():
    Ad, Bd = zoh(0.1)
    x, u = np.array([0.3, -0.2]), np.array([0.7])
    exact = Ad @ x + Bd @ u
    rk4 = NonlinearSystem(linear_field, 2, 1, dt=0.1, substeps=4)
    colloc = NonlinearSystem(linear_field, 2, 1, dt=0.1, integrator="collocation", substeps=2, collocation_degree=3)
    # RK4 error per sample ~ (h^5) * |A|^5 / 120; Radau-3 is of order 5
    np.testing.assert_allclose(rk4.step(x, u), exact, atol=1e-9)
    np.testing.assert_allclose(colloc.step(x, u), exact, atol=1e-9)
    for system in (rk4, colloc):
        A, B = system.jacobians(x, u)
        np.testing.assert_allclose(A, Ad, atol=1e-8)
        np.testing.assert_allclose(B, Bd, atol=1e-8)
    coarse = NonlinearSystem(linear_field, 2, 1, dt=0.1)
    assert 1e-9 < np.abs(coarse.step(x, u) - exact).max() < 1e-5  # one RK4 step: small but visible error


def test_rk4_step_matches_a_hand_written_rk4():
    system = NonlinearSystem(pendulum, 2, 1, dt=0.05, substeps=3)
    x, u = np.array([1.2, -0.4]), np.array([0.5])
    h, xk = 0.05 / 3, x.copy()
    for _ in range(3):
        k1 = pendulum(xk, u)
        k2 = pendulum(xk + h / 2 * k1, u)
        k3 = pendulum(xk + h / 2 * k2, u)
        k4 = pendulum(xk + h * k3, u)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    np.testing.assert_allclose(system.step(x, u), xk, rtol=1e-13)
    np.testing.assert_allclose(system.step(x, u, w=[0.1, 0.2]), xk + [0.1, 0.2], rtol=1e-13)


def test_jacobians_match_finite_differences_at_a_point_and_along_a_trajectory():
    quad = rc.examples.quadcopter_system()
    rng = np.random.default_rng(0)
    X, U = rng.normal(size=(5, 6)), rng.normal(size=(4, 2))
    A, B = quad.jacobians(X, U)  # (T+1, nx) states: the last is ignored
    assert A.shape == (4, 6, 6) and B.shape == (4, 6, 2)
    for k in range(4):
        A_fd = central_differences(lambda x: quad.step(x, U[k]), X[k])
        B_fd = central_differences(lambda u: quad.step(X[k], u), U[k])
        np.testing.assert_allclose(A[k], A_fd, atol=1e-7)
        np.testing.assert_allclose(B[k], B_fd, atol=1e-7)
        A_k, B_k = quad.jacobians(X[k], U[k])
        np.testing.assert_allclose(A_k, A[k], atol=1e-14)
    models = quad.linearize(X[:4], U)
    assert len(models) == 4 and isinstance(models[0], rc.LinearSystem)
    np.testing.assert_allclose(models[2].A, A[2], atol=1e-14)
    np.testing.assert_allclose(models[2].B, B[2], atol=1e-14)
    hover = quad.linearize(np.zeros(6), np.zeros(2))
    assert np.allclose(quad.step(np.zeros(6), np.zeros(2)), 0.0)  # hover is an equilibrium
    assert hover.dt == 0.1 and np.allclose(hover.C, np.eye(6))


def test_discrete_map_linearises_exactly_to_its_matrices():
    Ad, Bd = zoh(0.2)
    system = NonlinearSystem(lambda x, u: Ad @ x + Bd @ u, 2, 1, dt=0.2, time="discrete",
                             output=lambda x: np.array([x[0] + 2 * x[1]]))
    lin = system.linearize([0.5, 0.1], [0.3])
    np.testing.assert_allclose(lin.A, Ad, atol=1e-15)
    np.testing.assert_allclose(lin.B, Bd, atol=1e-15)
    np.testing.assert_allclose(lin.C, [[1.0, 2.0]])
    assert system.ny == 1 and system.output([1.0, 1.0]).tolist() == [3.0]


def test_casadi_expressions_and_functions_give_the_same_system():
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    rhs = ca.vertcat(x[1], -9.81 * ca.sin(x[0]) - 0.1 * x[1] + u[0])
    from_expr = NonlinearSystem.from_casadi(x, u, rhs, dt=0.05, output=x[0] ** 2)
    from_fun = NonlinearSystem(ca.Function("f", [x, u], [rhs]), dt=0.05)
    from_callable = NonlinearSystem(pendulum, 2, 1, dt=0.05)
    point = (np.array([0.4, 0.2]), np.array([0.1]))
    np.testing.assert_allclose(from_expr.step(*point), from_callable.step(*point), rtol=1e-14)
    np.testing.assert_allclose(from_fun.jacobians(*point)[0], from_callable.jacobians(*point)[0], rtol=1e-14)
    np.testing.assert_allclose(from_expr.output(point[0]), [0.16])
    np.testing.assert_allclose(from_expr.output_jacobians(point[0])[0], [[0.8, 0.0]])
    assert from_expr.derivatives == "casadi"


def test_output_as_a_casadi_function_of_x_alone():
    x = ca.SX.sym("x", 2)
    system = NonlinearSystem(pendulum, 2, 1, dt=0.05, output=ca.Function("h", [x], [ca.vertcat(ca.cos(x[0]), x[1])]))
    np.testing.assert_allclose(system.output([0.5, 2.0]), [np.cos(0.5), 2.0])
    C, D = system.output_jacobians([0.5, 2.0])
    np.testing.assert_allclose(C, [[-np.sin(0.5), 0.0], [0.0, 1.0]])
    assert not D.any() and system.derivatives == "casadi"


def test_untraceable_callable_falls_back_to_finite_differences_with_a_warning():
    with pytest.warns(RecedeWarning, match="finite differences"):
        system = NonlinearSystem(branching, 2, 1, dt=0.05)
    assert system.derivatives == "finite differences" and "finite differences" in repr(system)
    exact = NonlinearSystem(pendulum, 2, 1, dt=0.05)  # same field up to the constants
    x, u = np.array([0.4, 0.2]), np.array([0.1])
    reference = NonlinearSystem(lambda x, u: np.array([x[1], -np.sin(x[0]) + u[0]]), 2, 1, dt=0.05)
    np.testing.assert_allclose(system.step(x, u), reference.step(x, u), rtol=1e-14)
    A, B = system.jacobians(x, u)
    A_ref, B_ref = reference.jacobians(x, u)
    np.testing.assert_allclose(A, A_ref, atol=1e-7)
    np.testing.assert_allclose(B, B_ref, atol=1e-7)
    assert exact.derivatives == "casadi"


def test_pickle_round_trip_and_immutability():
    system = NonlinearSystem(pendulum, 2, 1, dt=0.05, substeps=2, names={"x": ("angle", "rate")})
    copy = pickle.loads(pickle.dumps(system))
    np.testing.assert_allclose(copy.step([0.1, 0.0], [0.0]), system.step([0.1, 0.0], [0.0]))
    assert copy.names["x"] == ("angle", "rate")
    with pytest.raises(AttributeError):
        system.dt = 0.1


def test_simulate_accepts_a_nonlinear_plant():
    Ad, Bd = zoh(0.1)
    plant = NonlinearSystem(linear_field, 2, 1, dt=0.1, substeps=8)
    mpc = rc.LinearMPC(rc.LinearSystem(Ad, Bd, dt=0.1), 10, weights=rc.Weights(x=[1.0, 1.0], u=0.1),
                       constraints=rc.Constraints(u=(-1.0, 1.0)))
    nonlinear = rc.simulate(plant, mpc, [1.0, 0.0], 30)
    linear = rc.simulate(rc.LinearSystem(Ad, Bd, dt=0.1), mpc.replace(), [1.0, 0.0], 30)
    np.testing.assert_allclose(nonlinear.x, linear.x, atol=1e-8)  # RK4 x8 vs the exact ZOH


@pytest.mark.parametrize("call, error, text", [
    (lambda: NonlinearSystem(3.0, 2, 1, dt=0.1), InvalidParameterError, "callable"),
    (lambda: NonlinearSystem(pendulum, dt=0.1), InvalidParameterError, "nx= and nu="),
    (lambda: NonlinearSystem(pendulum, 3, 1, dt=0.1), DimensionError, "nx=3"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.0), InvalidParameterError, "dt"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1, time="discrete", substeps=2), InvalidParameterError,
     "substeps"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1, integrator="euler"), InvalidParameterError, "integrator"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1, substeps=0), InvalidParameterError, "substeps"),
    (lambda: NonlinearSystem(lambda x, u: x[5], 2, 1, dt=0.1), InvalidParameterError, "failed on NumPy"),
    (lambda: NonlinearSystem(identity_function(), dt=0.1), DimensionError, "take \\(x, u\\)"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1, names={"x": ("a",)}), InvalidParameterError, "nx=2"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1, step=0.1), UnknownParameterError, "step"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1).step([1.0, 2.0, 3.0], [0.0]), DimensionError, "nx=2"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1).step([1.0, np.nan], [0.0]), InvalidParameterError, "NaN"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1).step([1.0, 0.0], [0.0], v=[1.0]), InvalidParameterError,
     "measured disturbance"),
    (lambda: NonlinearSystem(pendulum, 2, 1, dt=0.1).jacobians(np.ones((3, 2)), np.ones((5, 1))), DimensionError,
     "trajectories"),
    (lambda: NonlinearSystem.from_casadi(ca.SX.sym("x", 2) * 2, ca.SX.sym("u"), ca.SX.zeros(2), dt=0.1),
     InvalidParameterError, "symbols"),
])
def test_bad_inputs_raise_clear_errors(call, error, text):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecedeWarning)
        with pytest.raises(error, match=text):
            call()
