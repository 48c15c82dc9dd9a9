"""The ConvexSet protocol: Polytope, Box, Zonotope and Ellipsoid follow it with the same meaning.

Each identity below is exact in real arithmetic; the tolerances (1e-9 relative) leave room for round-off
of a few products and of one LP per direction (HiGHS at its default 1e-7 feasibility, far below the data).
"""

import numpy as np
import pytest

import recede as rc
from recede.sets import ConvexSet, Ellipsoid, Zonotope

RTOL = 1e-9
SETS = {
    "polytope": lambda: rc.Polytope([[1.0, 1.0], [-1.0, 2.0], [0.0, -1.0], [-1.0, -1.0]], [2.0, 3.0, 1.0, 2.5]),
    "box": lambda: rc.Box([-1.0, -0.5], [2.0, 0.5]),
    "zonotope": lambda: Zonotope([0.3, -0.2], [[1.0, 0.5, 0.0], [0.0, 0.4, 0.7]]),
    "ellipsoid": lambda: Ellipsoid([0.1, 0.4], [[2.0, 0.3], [0.3, 0.5]]),
}
DIRECTIONS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.3], [0.6, -0.8], [-2.0, -1.0]])
M = np.array([[1.5, -0.4], [0.2, 0.8]])
T = np.array([0.7, -1.1])


@pytest.fixture(params=sorted(SETS))
def S(request):
    return SETS[request.param]()


def test_each_set_follows_the_protocol(S):
    assert isinstance(S, ConvexSet) and S.dim == 2


def test_support_of_one_direction_and_of_rows(S):
    rows = np.asarray(S.support(DIRECTIONS), dtype=float)
    assert rows.shape == (len(DIRECTIONS),) and np.all(np.isfinite(rows))
    for d, h in zip(DIRECTIONS, rows):
        one = S.support(d)
        assert np.ndim(one) == 0 and float(one) == pytest.approx(h, rel=RTOL, abs=RTOL)


def test_support_is_positively_homogeneous_and_subadditive(S):
    a, b = DIRECTIONS[2], DIRECTIONS[3]
    assert S.support(3.0 * a) == pytest.approx(3.0 * S.support(a), rel=RTOL, abs=RTOL)
    assert S.support(a + b) <= S.support(a) + S.support(b) + RTOL


def test_affine_image_has_the_mapped_support(S):
    image = S.affine_map(M, T)
    assert isinstance(image, ConvexSet) and image.dim == 2
    expected = np.asarray(S.support(DIRECTIONS @ M), dtype=float) + DIRECTIONS @ T
    np.testing.assert_allclose(image.support(DIRECTIONS), expected, rtol=RTOL, atol=RTOL)
    linear = S.affine_map(M)  # no offset: the linear map alone
    np.testing.assert_allclose(linear.support(DIRECTIONS), S.support(DIRECTIONS @ M), rtol=RTOL, atol=RTOL)


def test_volume_scales_with_the_determinant(S):
    assert S.volume() > 0.0
    assert S.affine_map(M, T).volume() == pytest.approx(abs(np.linalg.det(M)) * S.volume(), rel=1e-8)


def test_membership_agrees_with_the_support_function(S):
    """A point inside every supporting half-space ``d' x <= h(d)`` (many directions) with a clear margin is
    contained; a point beyond one of them is not; ``x in S`` is ``S.contains(x)``."""
    angles = np.linspace(0.0, 2.0 * np.pi, 721)[:-1]
    D = np.column_stack([np.cos(angles), np.sin(angles)])
    h = np.asarray(S.support(D), dtype=float)
    points = np.random.default_rng(0).uniform(-3.0, 3.0, size=(400, 2))
    slack = np.min(h[None, :] - points @ D.T, axis=1)  # > 0: inside every sampled supporting half-space
    inside, outside = points[slack > 0.05], points[slack < -1e-6]
    assert len(inside) > 20 and len(outside) > 20
    assert all(S.contains(x) and x in S for x in inside)
    assert not any(S.contains(x) or x in S for x in outside)


def test_pontryagin_difference_by_any_protocol_set(S):
    """``P - S`` keeps P's rows, each tightened by ``h_S`` of its normal."""
    P = rc.Box([-5.0, -5.0], [5.0, 5.0])
    D = P - S
    np.testing.assert_allclose(D.b, P.b - np.asarray(S.support(P.A), dtype=float), rtol=RTOL, atol=RTOL)
