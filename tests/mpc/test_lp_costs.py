"""NormWeights and PWACost: validation, resolution at a model's sizes, evaluation, immutability."""

import pickle

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, UnknownParameterError


# -- NormWeights ------------------------------------------------------------------------------------------
def test_norm_weights_take_any_real_matrix_and_resolve_scalars_and_vectors():
    W = np.array([[1.0, -2.0], [0.0, 3.0], [0.5, 0.5]])  # (3, 2): not square, symmetric or PSD
    w = rc.NormWeights(y=W, x=-2.0, u=[1.0, -0.5], du=[[1.0, 1.0]], terminal=[[0.0, 1.0], [1.0, 0.0]])
    Qy, Qx, Ru, Rdu, P = w.resolve(nx=2, nu=2, ny=2)
    np.testing.assert_array_equal(Qy, W)
    np.testing.assert_array_equal(Qx, -2.0 * np.eye(2))
    np.testing.assert_array_equal(Ru, np.diag([1.0, -0.5]))
    np.testing.assert_array_equal(Rdu, [[1.0, 1.0]])
    np.testing.assert_array_equal(P, [[0.0, 1.0], [1.0, 0.0]])  # indefinite: a permutation
    absent = rc.NormWeights(y=1.0).resolve(nx=3, nu=1, ny=2)
    assert absent.Qx.shape == (3, 3) and not absent.Qx.any() and not absent.P.any()
    np.testing.assert_array_equal(absent.Qy, np.eye(2))


def test_norm_weights_name_the_term_for_bad_values():
    with pytest.raises(InvalidParameterError, match=r"NormWeights\.y must not contain NaN or infinite .*found nan"):
        rc.NormWeights(y=[[1.0, np.nan]])
    with pytest.raises(InvalidParameterError, match=r"NormWeights\.du must not contain NaN or infinite .*found inf"):
        rc.NormWeights(du=np.inf)
    with pytest.raises(InvalidParameterError, match=r"NormWeights\.terminal must be .*'lqr' is a quadratic"):
        rc.NormWeights(terminal="lqr")
    with pytest.raises(InvalidParameterError, match=r"NormWeights\.x must be numeric"):
        rc.NormWeights(x=[[1.0], [1.0, 2.0]])
    with pytest.raises(DimensionError, match=r"NormWeights\.u must be a scalar, a vector .*shape \(1, 1, 1\)"):
        rc.NormWeights(u=np.ones((1, 1, 1)))
    with pytest.raises(DimensionError, match=r"NormWeights\.y must have at least one row"):
        rc.NormWeights(y=np.zeros((0, 2)))
    with pytest.raises(DimensionError, match=r"NormWeights\.x must have nx=3 columns \(it acts on the state"):
        rc.NormWeights(x=np.ones((4, 2))).resolve(nx=3, nu=1, ny=1)
    with pytest.raises(DimensionError, match=r"NormWeights\.du as a vector is a diagonal of nu=1 entries"):
        rc.NormWeights(du=[1.0, 2.0]).resolve(nx=3, nu=1, ny=1)
    with pytest.raises(UnknownParameterError):
        rc.NormWeights(Q=1.0)


def test_norm_weights_are_frozen_pickle_and_replace():
    w = rc.NormWeights(y=[[1.0, -1.0]], du=0.1)
    with pytest.raises(AttributeError, match="immutable"):
        w.y = None
    with pytest.raises(AttributeError):
        w.not_an_attribute = 1
    assert not w.y.flags.writeable
    again = pickle.loads(pickle.dumps(w))
    np.testing.assert_array_equal(again.y, w.y)
    changed = w.replace(du=None)
    assert changed.du is None and w.du is not None
    assert repr(w) == "NormWeights(y=<(1, 2)>, du=<()>)"


# -- PWACost ----------------------------------------------------------------------------------------------
def test_pwa_cost_evaluates_the_max_of_its_affine_pieces():
    rng = np.random.default_rng(0)
    F, g = rng.standard_normal((4, 3)), rng.standard_normal(4)
    cost = rc.PWACost(F, g)
    E = rng.standard_normal((50, 3))
    expected = np.array([max(F[j] @ e + g[j] for j in range(4)) for e in E])
    np.testing.assert_allclose(cost(E), expected, rtol=0, atol=1e-12)
    assert isinstance(cost(E[0]), float) and abs(cost(E[0]) - expected[0]) <= 1e-12
    assert cost.n == 3 and repr(cost) == "PWACost(pieces=4, n=3)"
    np.testing.assert_array_equal(rc.PWACost([[1.0], [-1.0]]).g, [0.0, 0.0])
    np.testing.assert_array_equal(rc.PWACost([[1.0], [-1.0]], 0.5).g, [0.5, 0.5])  # a scalar g broadcasts


def test_pwa_cost_validation_names_the_argument():
    with pytest.raises(InvalidParameterError, match=r"F of PWACost must be a matrix \(m, n\), one row F_j per"):
        rc.PWACost([1.0, -1.0])  # ambiguous: two pieces of a scalar, or one linear piece of a 2-vector
    with pytest.raises(InvalidParameterError, match="F of PWACost must not contain NaN"):
        rc.PWACost([[np.nan]])
    with pytest.raises(DimensionError, match=r"g of PWACost must have rows of F=2 entries"):
        rc.PWACost([[1.0], [-1.0]], [0.0, 1.0, 2.0])
    with pytest.raises(InvalidParameterError, match="g of PWACost must not contain NaN or infinite"):
        rc.PWACost([[1.0], [-1.0]], [0.0, np.inf])
    with pytest.raises(DimensionError, match="at least one row"):
        rc.PWACost(np.zeros((0, 2)))
    with pytest.raises(DimensionError, match=r"e of PWACost must have shape \(n,\) or \(T, n\) with n=1"):
        rc.PWACost([[1.0]])([1.0, 2.0])


def test_pwa_cost_is_frozen_and_pickles():
    cost = rc.PWACost([[1.0, 0.0], [0.0, 1.0]], [0.0, -1.0])
    with pytest.raises(AttributeError):
        cost.F = None
    assert not cost.F.flags.writeable and not cost.g.flags.writeable
    again = pickle.loads(pickle.dumps(cost))
    assert again([2.0, 5.0]) == cost([2.0, 5.0]) == 4.0
