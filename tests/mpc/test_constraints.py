"""Constraints: the accepted forms, their resolution to a model's sizes, and the errors."""

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError

SIZES = {"u": 2, "du": 2, "y": 1, "x": 3}


def test_forms_resolve_to_bounds():
    cons = rc.Constraints(u=(-1, [2, 3]), du=0.5, y=rc.Box([-4], [4]), x=(None, np.inf))
    res = cons.resolve(SIZES, "test")
    np.testing.assert_array_equal(res.bounds["u"][0], [-1, -1])
    np.testing.assert_array_equal(res.bounds["u"][1], [2, 3])
    np.testing.assert_array_equal(res.bounds["du"][0], [-0.5, -0.5])
    np.testing.assert_array_equal(res.bounds["y"][1], [4])
    assert np.isinf(res.bounds["x"][0]).all() and np.isinf(res.bounds["x"][1]).all()
    assert res.polytopes == {} and res.rho == 0.0 and res.terminal_set is None


def test_polytopes_soft_and_terminal_set():
    P = rc.Polytope(np.array([[1.0, 1.0]]), [1.0])
    cons = rc.Constraints(u=P, y=(-1, 1), soft={"y": {"rho": 1e3, "v_min": 0.0, "v_max": 2.0}},
                          terminal_set=(np.eye(3), np.ones(3)))
    res = cons.resolve(SIZES, "test")
    assert res.polytopes["u"] is P and res.rho == 1e3
    np.testing.assert_array_equal(res.soft["y"][1], [2.0])
    assert isinstance(res.terminal_set, rc.Polytope) and res.terminal_set.dim == 3
    assert cons.replace(u=None).u is None and cons.u is P


def test_soft_rhos_must_agree():
    with pytest.raises(InvalidParameterError, match="rho values must agree"):
        rc.Constraints(y=(-1, 1), x=(-1, 1), soft={"y": 1.0, "x": 2.0})
    both = rc.Constraints(y=(-1, 1), x=(-1, 1), soft={"y": 5.0, "x": {"rho": 5.0}})
    assert both.resolve(SIZES, "t").rho == 5.0


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(u=([-1, -1, -1], 1)), DimensionError, "nu=2"),
    (dict(x=rc.Box([-1], [1])), DimensionError, "Box of dimension 1"),
    (dict(terminal_set=(np.eye(2), np.ones(2))), DimensionError, "terminal_set has dimension 2"),
    (dict(y=(-1, 1), soft={"y": {"rho": 1.0, "v_max": [1.0, 1.0]}}), DimensionError, "v_max"),
    (dict(du=(0.1, 1)), InvalidParameterError, "du = 0"),
])
def test_resolution_errors(kwargs, error, match):
    with pytest.raises(error, match=match):
        rc.Constraints(**kwargs).resolve(SIZES, "test")


@pytest.mark.parametrize("kwargs, match", [
    (dict(u="1"), "pair"),
    (dict(y=(-1, 1), soft=[("y", 1)]), "mapping"),
    (dict(y=(-1, 1), soft={"y": {"weight": 1}}), "needs 'rho'"),
    (dict(y=(-1, 1), soft={"y": {"rho": 1, "v_min": -1}}), ">= 0"),
    (dict(u=-2.0), ">= 0"),
])
def test_form_errors(kwargs, match):
    with pytest.raises(InvalidParameterError, match=match):
        rc.Constraints(**kwargs)


def test_immutable_and_repr():
    cons = rc.Constraints(u=1.0, y=(-1, 1), soft={"y": 10.0})
    with pytest.raises(AttributeError):
        cons.u = 2.0
    assert repr(cons) == "Constraints(u, y, soft=y)"


def test_constraints_pickle_as_their_fields():
    import pickle

    c = rc.Constraints(u=(-1, 1), y=([-1.0, -2.0], [1.0, 2.0]), x=rc.Box([-5, -5], [5, 5]),
                       soft={"y": {"rho": 100.0, "v_min": [1.0, 0.0], "v_max": 1.0}},
                       terminal_set=rc.Polytope(np.eye(2), [1.0, 1.0]))
    back = pickle.loads(pickle.dumps(c))
    sizes = {"u": 1, "du": 1, "y": 2, "x": 2}
    a, b = c.resolve(sizes, "test"), back.resolve(sizes, "test")
    for key in sizes:
        np.testing.assert_array_equal(a.bounds[key][0], b.bounds[key][0])
        np.testing.assert_array_equal(a.bounds[key][1], b.bounds[key][1])
    assert a.rho == b.rho == 100.0
    np.testing.assert_array_equal(a.soft["y"][0], b.soft["y"][0])
    np.testing.assert_array_equal(back.terminal_set.b, [1.0, 1.0])


def test_pair_of_vectors_of_different_lengths_is_rejected_at_once():
    with pytest.raises(DimensionError, match=r"Constraints.du has lo of length 2 and hi of length 1"):
        rc.Constraints(du=([1.0, 2.0], [0.5]))
    rc.Constraints(du=([-1.0, -2.0], 0.5))  # a scalar still broadcasts
