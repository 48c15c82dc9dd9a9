"""DC models: the polynomial SDP split, DC networks, combinations and exact quadratic-over-linear forms."""

import pickle

import numpy as np
import pytest

import recede as rc
from recede.systems import (DCCombination, DCDynamics, DCStack, ParametricDC, QuadraticOverLinear, dc_split,
                            fit_dc_network, fit_dc_polynomial, monomials)
from recede.systems._dc_fit import _basis


def notes_function(Z):
    """The notes' example f(x) = exp(-2 (x2 - 0.4)^2 - 2 x1^2)."""
    return np.exp(-2.0 * (Z[:, 1] - 0.4) ** 2 - 2.0 * Z[:, 0] ** 2)


@pytest.fixture(scope="module")
def notes_split():
    rng = np.random.default_rng(0)
    Z = rng.uniform(-1.0, 1.0, (50, 2))  # N_s = 50 samples, d = 4 as in the notes
    return Z, fit_dc_polynomial(Z, notes_function(Z), 4, domain=([-1, -1], [1, 1]))


def numerical_jacobian(fn, z, eps=1e-6):
    cols = [(fn(z + eps * e) - fn(z - eps * e)) / (2 * eps) for e in np.eye(z.size)]
    return np.column_stack(cols)


def test_polynomial_split_reproduces_least_squares_fit(notes_split):
    Z, model = notes_split
    E = monomials(2, 4)
    assert E.shape[0] == 15  # the notes' 15 monomials (their G, H are 15 x 15)
    coef = np.linalg.lstsq(_basis(Z, E), notes_function(Z), rcond=None)[0]  # independent least squares
    np.testing.assert_allclose(model.coef_f[0], coef, atol=1e-8)
    T = np.random.default_rng(1).uniform(-1, 1, (300, 2))
    np.testing.assert_allclose(model.value(T)[:, 0], _basis(T, E) @ coef, atol=1e-8)
    np.testing.assert_allclose(model.convex(T) - model.concave(T), model.value(T), atol=1e-12)


def test_polynomial_parts_are_convex_with_the_sdp_margin(notes_split):
    _, model = notes_split
    assert model.margin[0] > 1e-3
    for z in np.random.default_rng(2).uniform(-1.5, 1.5, (200, 2)):  # SOS-convex: everywhere, not only the data box
        Hg, Hh = model.hessians(z)
        assert np.linalg.eigvalsh(Hg[0]).min() >= model.margin[0] - 1e-6
        assert np.linalg.eigvalsh(Hh[0]).min() >= model.margin[0] - 1e-6


def test_polynomial_gradients_and_hessians_match_finite_differences(notes_split):
    _, model = notes_split
    z = np.array([0.3, -0.2])
    np.testing.assert_allclose(model.convex_jacobian(z), numerical_jacobian(model.convex, z), atol=1e-7)
    np.testing.assert_allclose(model.concave_jacobian(z), numerical_jacobian(model.concave, z), atol=1e-7)
    Hg, _ = model.hessians(z)
    num = numerical_jacobian(lambda x: model.convex_jacobian(x)[0], z)
    np.testing.assert_allclose(Hg[0], num, atol=1e-6)


def test_split_of_an_indefinite_quadratic_is_exact():
    E = monomials(2, 2)
    coef = np.zeros((1, E.shape[0]))
    coef[0, [tuple(e) for e in E].index((1, 1))] = 1.0  # f = x1 x2
    model = dc_split(E, coef)
    z = np.random.default_rng(3).normal(size=(20, 2))
    np.testing.assert_allclose(model.value(z)[:, 0], z[:, 0] * z[:, 1], atol=1e-9)
    Hg, Hh = model.hessians(z[0])
    assert np.linalg.eigvalsh(Hg[0]).min() > 0 and np.linalg.eigvalsh(Hh[0]).min() > 0


def test_dc_network_weights_signs_convexity_and_gradient():
    rng = np.random.default_rng(0)
    Z = rng.uniform(-1, 1, (200, 2))
    net = fit_dc_network(Z, notes_function(Z), (12, 12), max_iterations=600)
    assert all(np.all(T >= 0) for T in net.Theta[:-1])          # hidden-to-hidden weights non-negative
    assert np.any(net.Theta[-1] < 0)                              # the last layer is free (and uses it)
    T = rng.uniform(-1, 1, (400, 2))
    assert np.sqrt(np.mean((net.value(T)[:, 0] - notes_function(T)) ** 2)) < 0.05
    a, b = rng.uniform(-2, 2, (500, 2)), rng.uniform(-2, 2, (500, 2))
    for part in (net.convex, net.concave):                        # midpoint convexity of g and h
        assert np.all(part(0.5 * (a + b)) <= 0.5 * (part(a) + part(b)) + 1e-12)
    z = np.array([0.37, -0.21])
    np.testing.assert_allclose(net.jacobian(z), numerical_jacobian(net.value, z), atol=1e-6)


def test_quadratic_over_linear_gives_exact_ratios_and_combinations_stay_dc():
    e = np.eye(3)  # z = (c, V, u)
    ratio = DCCombination([QuadraticOverLinear(e[2] + e[0], 0.0, e[1], 10.0),
                           QuadraticOverLinear(e[2] - e[0], 0.0, e[1], 10.0)], [0.25, -0.25])
    z = np.random.default_rng(4).uniform(0, 2, (50, 3))
    np.testing.assert_allclose(ratio.value(z)[:, 0], z[:, 2] * z[:, 0] / (10 + z[:, 1]), rtol=1e-12)
    stack = DCStack([ratio, QuadraticOverLinear(e[2], 1.0, e[1], 10.0)], 3)
    assert stack.n_outputs == 2
    np.testing.assert_allclose(stack.jacobian(z[0]), numerical_jacobian(stack.value, z[0]), atol=1e-7)
    for part in (ratio.convex, ratio.concave):
        a, b = z[:25], z[25:]
        assert np.all(part(0.5 * (a + b)) <= 0.5 * (part(a) + part(b)) + 1e-12)


def test_dynamics_and_parametric_models():
    E = monomials(2, 2)
    coef = np.zeros((1, E.shape[0]))
    coef[0, [tuple(e) for e in E].index((2, 0))] = -1.0  # phi = -x1^2 (concave)
    phi = dc_split(E, coef)
    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.0], [0.1]])
    model = DCDynamics(A, B, phi=phi, S=np.hstack([np.eye(2), np.zeros((2, 1))]), E=np.array([[0.0], [0.1]]))
    x, u = np.array([0.5, -0.2]), np.array([0.3])
    np.testing.assert_allclose(model.step(x, u), A @ x + B @ u + np.array([0.0, -0.1 * 0.25]), atol=1e-9)
    z = np.concatenate([x, u])
    np.testing.assert_allclose(model.jacobian(z), numerical_jacobian(model.value, z), atol=1e-7)
    par = ParametricDC(model, [DCDynamics(np.zeros((2, 2)), np.zeros((2, 1)), phi=phi,
                                          S=np.hstack([np.eye(2), np.zeros((2, 1))]), E=np.array([[1.0], [0.0]]))])
    theta = np.array([-2.0])
    np.testing.assert_allclose(par.at(theta).value(z), par.value(z, theta), atol=1e-12)
    np.testing.assert_allclose(par.regressor(z), [[-0.25], [0.0]], atol=1e-9)
    again = pickle.loads(pickle.dumps(par))
    np.testing.assert_allclose(again.value(z, theta), par.value(z, theta))


def test_invalid_inputs_raise():
    with pytest.raises(rc.errors.RecedeError):
        fit_dc_polynomial(np.zeros((3, 2)), np.zeros(3), 4)            # fewer samples than monomials
    with pytest.raises(rc.errors.RecedeError):
        DCCombination([], [])
    with pytest.raises(rc.errors.RecedeError):
        DCDynamics(np.eye(2), np.zeros((2, 1)), phi="not a model")
    with pytest.raises(rc.errors.DimensionError):
        QuadraticOverLinear([1.0, 0.0], 0.0, [1.0], 1.0)
    with pytest.raises(AttributeError):
        QuadraticOverLinear([1.0], 0.0, [1.0], 1.0).a0 = 2.0
