"""Weights: accepted forms, validation, immutability, replace."""

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError, UnknownParameterError


def test_forms_are_kept_and_resolved_by_the_controller():
    w = rc.Weights(y=[100, 10], du=1e-4, terminal="lqr", u=np.diag([1.0, 2.0]))
    assert w.terminal == "lqr" and w.x is None
    np.testing.assert_array_equal(w.y, [100, 10])
    plant = rc.LinearSystem(np.eye(2) * 0.9, np.eye(2), dt=1.0)
    mpc = rc.LinearMPC(plant, 3, weights=w)
    np.testing.assert_array_equal(mpc.Qy, np.diag([100.0, 10.0]))
    np.testing.assert_array_equal(mpc.Rdu, 1e-4 * np.eye(2))
    np.testing.assert_array_equal(mpc.Qx, np.zeros((2, 2)))
    # terminal "lqr": P + Qt solves the DARE for (A, B, Qt, Ru)
    Qt = mpc.Qx + plant.C.T @ mpc.Qy @ plant.C
    np.testing.assert_allclose(mpc.P + Qt, rc.dare(plant.A, plant.B, Qt, mpc.Ru), rtol=1e-12)


def test_immutable_and_replace():
    w = rc.Weights(y=1.0)
    with pytest.raises(AttributeError):
        w.y = 2.0
    with pytest.raises(ValueError):
        w.y[...] = 3.0
    w2 = w.replace(du=0.5)
    assert w2.du == 0.5 and w.du is None and w2.y == 1.0
    with pytest.raises(UnknownParameterError):
        w.replace(yy=1)
    assert "y=" in repr(w2) and "du=" in repr(w2)


@pytest.mark.parametrize("bad, match", [
    (dict(y=[[1, 2], [3, 4]]), "symmetric"),
    (dict(x=np.ones((2, 3))), "square"),
    (dict(u="big"), "Weights.u"),
    (dict(du=[1, np.inf]), "finite"),
    (dict(terminal=[[-1.0]]), "positive semidefinite"),
    (dict(y=np.ones((2, 2, 2, 2))), "scalar, a vector"),  # (N, n, n) is a per-stage weight; 4-D is nothing
    (dict(terminal=np.ones((2, 2, 2))), "scalar, a vector"),  # one terminal weight, never per stage
    (dict(x=np.ones((2, 2, 3))), r"shape \(N, n, n\)"),
    (dict(u=np.stack([np.eye(2), -np.eye(2)])), r"Weights\.u\[1\].*positive semidefinite"),
    (dict(du=np.full((2, 1, 1), np.nan)), "finite"),
])
def test_rejects(bad, match):
    with pytest.raises(InvalidParameterError, match=match):
        rc.Weights(**bad)


def test_weights_pickle_as_their_fields():
    import pickle

    w = rc.Weights(y=[1.0, 2.0], u=3.0, du=[[2.0, 0.5], [0.5, 1.0]], terminal="lqr")
    back = pickle.loads(pickle.dumps(w))
    assert back.terminal == "lqr" and back.x is None
    np.testing.assert_array_equal(back.y, w.y)
    np.testing.assert_array_equal(back.du, w.du)
    with pytest.raises(AttributeError):
        back.y = None  # still frozen


def test_resolve_gives_the_matrices_at_the_model_sizes():
    from recede.mpc._weights import StageWeights

    got = rc.Weights(y=2.0, x=[1.0, 3.0], du=np.array([[2.0, 1.0], [1.0, 2.0]]), terminal="lqr").resolve(2, 2, 1)
    assert isinstance(got, StageWeights)
    np.testing.assert_array_equal(got.Qy, [[2.0]])
    np.testing.assert_array_equal(got.Qx, np.diag([1.0, 3.0]))
    np.testing.assert_array_equal(got.Ru, np.zeros((2, 2)))  # absent: zeros
    np.testing.assert_array_equal(got.Rdu, [[2.0, 1.0], [1.0, 2.0]])
    assert got.P == "lqr"
    np.testing.assert_array_equal(rc.Weights(terminal=4.0).resolve(3, 1, 1).P, 4.0 * np.eye(3))
    with pytest.raises(DimensionError, match=r"Weights\.x must be nx=2x2"):
        rc.Weights(x=np.eye(3)).resolve(2, 1, 1)


def test_lqr_terminal_weight_is_the_cost_to_go_beyond_the_stage_weight():
    # P + Qt is the fixed point of the Riccati recursion, found here by iterating it (an independent route)
    from recede.mpc._weights import lqr_terminal_weight

    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]])
    Qt, Ru = np.diag([1.0, 0.5]), np.array([[0.3]])
    S = Qt.copy()
    for _ in range(2000):
        S = Qt + A.T @ S @ A - A.T @ S @ B @ np.linalg.solve(Ru + B.T @ S @ B, B.T @ S @ A)
    np.testing.assert_allclose(lqr_terminal_weight(A, B, Qt, Ru) + Qt, S, rtol=1e-9)
    with pytest.raises(InvalidParameterError, match=r"needs Weights\.u \(Ru\) symmetric positive definite"):
        lqr_terminal_weight(A, B, Qt, np.zeros((1, 1)))
