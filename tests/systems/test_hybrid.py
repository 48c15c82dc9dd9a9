"""PWA and MLD systems: the big-M translation against the PWA map, LP-derived bounds, logic rows, errors."""

import pickle

import numpy as np
import pytest

import recede as rc
from recede.errors import DimensionError, InvalidParameterError
from recede.systems import MLDSystem, PWASystem, equivalence, exactly_one, implication, product
from recede.systems._logic import extremes


def rotation(a):
    return 0.8 * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def bemporad_morari():
    B = np.array([[0.0], [1.0]])
    regions = [rc.Polytope([[-1.0, 0.0]], [0.0]), rc.Polytope([[1.0, 0.0]], [0.0])]  # x1 >= 0, x1 <= 0
    return PWASystem([rotation(np.pi / 3), rotation(-np.pi / 3)], [B, B], regions)


def three_modes():
    """Regions over (x, u) that depend on the input, with affine terms."""
    rng = np.random.default_rng(4)
    A = [rng.uniform(-0.5, 0.5, (2, 2)) for _ in range(3)]
    B = [rng.uniform(-1, 1, (2, 1)) for _ in range(3)]
    f = [rng.uniform(-1, 1, 2) for _ in range(3)]
    # split (x, u) space by x1 + u <= -1, -1 <= x1 + u <= 1, x1 + u >= 1
    a = np.array([1.0, 0.0, 1.0])
    regions = [rc.Polytope([a], [-1.0]), rc.Polytope([-a, a], [1.0, 1.0]), rc.Polytope([-a], [-1.0])]
    return PWASystem(A, B, regions, f=f)


DOMAIN = (rc.Box([-10, -10], [10, 10]), (-1.0, 1.0))


@pytest.mark.parametrize("make", [bemporad_morari, three_modes])
def test_mld_step_equals_pwa_step_at_sampled_points(make):
    pwa = make()
    mld = pwa.to_mld(DOMAIN)
    rng = np.random.default_rng(0)
    for _ in range(60):
        x, u = rng.uniform(-10, 10, 2), rng.uniform(-1, 1, 1)
        np.testing.assert_allclose(mld.step(x, u), pwa.step(x, u), atol=1e-8)
        delta, z = mld.auxiliary(x, u)
        assert mld.mode_of(delta) == pwa.mode(x, u)
        assert delta.sum() == 1.0


def test_big_m_bounds_contain_sampled_values():
    pwa = three_modes()
    mld = pwa.to_mld(DOMAIN)
    D = rc.Polytope(np.vstack([np.eye(3), -np.eye(3)]), [10, 10, 1, 10, 10, 1])
    rng = np.random.default_rng(1)
    W = np.column_stack([rng.uniform(-10, 10, (2000, 2)), rng.uniform(-1, 1, 2000)])
    for i in range(pwa.n_modes):
        G = np.hstack([pwa.A[i], pwa.B[i]])
        lo, hi = extremes(G, D)
        values = W @ G.T
        assert np.all(values >= lo - 1e-9) and np.all(values <= hi + 1e-9)
        # and they are tight: a vertex of the box attains them
        corners = np.array(np.meshgrid([-10, 10], [-10, 10], [-1, 1])).reshape(3, -1).T
        np.testing.assert_allclose(lo, (corners @ G.T).min(axis=0), atol=1e-9)
        np.testing.assert_allclose(hi, (corners @ G.T).max(axis=0), atol=1e-9)
    # every sampled point with its own mode's (delta, z) satisfies the MLD rows
    for w in W[:200]:
        x, u = w[:2], w[2:]
        i = pwa.mode(x, u)
        delta = np.eye(3)[i]
        z = np.zeros(6)
        z[2 * i: 2 * i + 2] = pwa.A[i] @ x + pwa.B[i] @ u + pwa.f[i]
        assert np.all(mld.E2 @ delta + mld.E3 @ z <= mld.E1 @ u + mld.E4 @ x + mld.E5 + 1e-9)


def test_logic_helpers_encode_their_statements():
    D = rc.Box([-2.0, -3.0], [4.0, 1.0])
    a, b = np.array([1.0, 2.0]), 0.5
    eq = equivalence(0, a, b, D, n_delta=1)
    imp = implication(0, a[None, :], [b], D, n_delta=1)
    prod = product(0, [0], a[None, :], [0.3], D, n_delta=1, n_z=1)
    one = exactly_one([0, 1], n_delta=2, nw=2)
    rng = np.random.default_rng(2)
    for w in rng.uniform([-2, -3], [4, 1], (300, 2)):
        truth = float(a @ w <= b)
        if abs(a @ w - b) > 1e-3:
            assert eq.holds(w, [truth], np.zeros(0)) and not eq.holds(w, [1 - truth], np.zeros(0))
            assert imp.holds(w, [1.0], np.zeros(0)) == bool(truth)
        assert imp.holds(w, [0.0], np.zeros(0))
        g = a @ w + 0.3
        for d in (0.0, 1.0):
            assert prod.holds(w, [d], [d * g])
            assert not prod.holds(w, [d], [d * g + 0.01]) and not prod.holds(w, [d], [d * g - 0.01])
    assert one.holds(np.zeros(2), [1, 0], np.zeros(0)) and not one.holds(np.zeros(2), [1, 1], np.zeros(0))
    assert not one.holds(np.zeros(2), [0, 0], np.zeros(0))


def test_mld_from_rows_by_hand_matches_a_saturation():
    """x+ = 0.5 x + min(u - 1, 0) on |u| <= 2 written with HYSDEL-style rows (two binaries, one z)."""
    D = rc.Box([-5.0, -2.0], [5.0, 2.0])  # w = (x, u)
    rows = (equivalence(0, [0.0, 1.0], 1.0, D, n_delta=2, n_z=1)       # d0 <=> u <= 1
            + equivalence(1, [0.0, -1.0], 1.0, D, n_delta=2, n_z=1)   # d1 <=> u >= -1
            + product(0, [0], [[0.0, 1.0]], [-1.0], D, n_delta=2, n_z=1))  # z = d0 (u - 1)
    # an implication that holds on the whole domain adds no row
    extra = implication(1, [[0.0, -1.0]], [2.0], D, n_delta=2, n_z=1)
    assert extra.n_rows == 0
    rows = rows + extra
    mld = MLDSystem.from_rows([[0.5]], [[0.0]], [[0.0, 0.0]], [[1.0]], rows)
    for u in (-0.5, 0.3, 0.9):
        np.testing.assert_allclose(mld.step([1.0], [u]), [0.5 + (u - 1.0)], atol=1e-8)
    for u in (1.5, 1.9):
        np.testing.assert_allclose(mld.step([1.0], [u]), [0.5], atol=1e-8)


def test_mode_and_errors_name_the_argument():
    pwa = bemporad_morari()
    assert pwa.mode([1.0, 0.0], [0.0]) == 0 and pwa.mode([-1.0, 0.0], [0.0]) == 1
    assert pwa.mode([0.0, 0.0], [0.0]) == 0  # closed regions share x1 = 0: the lowest index wins
    partial = PWASystem([np.eye(2)], [np.ones((2, 1))], [rc.Box([0, 0], [1, 1])])
    with pytest.raises(InvalidParameterError, match="no mode's region"):
        partial.step([2.0, 0.0], [0.0])
    with pytest.raises(InvalidParameterError, match="no mode's region"):
        partial.mode([2.0, 0.0], [0.0])
    with pytest.raises(DimensionError, match=r"regions\[1\]"):
        PWASystem([np.eye(2)] * 2, [np.ones((2, 1))] * 2, [rc.Box([0, 0], [1, 1]), rc.Box([0], [1])])
    with pytest.raises(DimensionError, match=r"B\[1\]"):
        PWASystem([np.eye(2)] * 2, [np.ones((2, 1)), np.ones((3, 1))], [rc.Box([0, 0], [1, 1])] * 2)
    with pytest.raises(DimensionError, match="one entry per mode"):
        PWASystem([np.eye(2)] * 2, [np.ones((2, 1))], [rc.Box([0, 0], [1, 1])] * 2)
    with pytest.raises(InvalidParameterError, match="'regions'"):
        PWASystem([np.eye(2)], [np.ones((2, 1))], rc.Box([0, 0], [1, 1]))
    with pytest.raises(InvalidParameterError, match="unbounded"):
        pwa.to_mld((rc.Box([-10, -np.inf], [10, 10]), (-1, 1)))
    with pytest.raises(DimensionError, match="bounds"):
        pwa.to_mld(rc.Box([-1, -1], [1, 1]))
    with pytest.raises(DimensionError, match="E4"):
        MLDSystem(np.eye(2), np.ones((2, 1)), np.zeros((2, 1)), np.zeros((2, 0)), np.zeros((1, 1)), np.zeros((1, 1)),
                  np.zeros((1, 0)), np.zeros((1, 3)), [1.0])
    mld = pwa.to_mld(DOMAIN)
    with pytest.raises(InvalidParameterError, match="outside the MLD system's domain"):
        mld.step([11.0, 0.0], [0.0])


def test_pickling_and_simulation_as_a_plant():
    pwa = bemporad_morari()
    mld = pwa.to_mld(DOMAIN)
    for obj in (pwa, mld):
        again = pickle.loads(pickle.dumps(obj))
        np.testing.assert_allclose(again.step([1.0, 2.0], [0.5]), obj.step([1.0, 2.0], [0.5]), atol=1e-9)
    assert "modes=2" in repr(pwa) and "n_delta=2" in repr(mld)
    with pytest.raises(AttributeError):
        pwa.dt = 2.0
    # rc.simulate takes a PWASystem plant as it is (duck-typed step/output)
    ctrl = rc.LinearMPC(rc.LinearSystem(rotation(np.pi / 3), [[0.0], [1.0]], dt=1.0), 5, weights=rc.Weights(x=1.0, u=1.0),
                        constraints=rc.Constraints(u=(-1, 1)))
    sim = rc.simulate(pwa, ctrl, [1.0, 1.0], 5)
    x = np.array([1.0, 1.0])
    for t in range(5):
        x = pwa.step(x, sim.u[t])
    np.testing.assert_allclose(sim.x[-1], x, atol=1e-12)
