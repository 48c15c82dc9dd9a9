"""The tolerance policy of recede.sets (``recede.sets._tolerance``): relative to the data, margins reported.

A margin of -3e-9 on data of unit size (rounding, LP feasibility) must not flip a check; a violation of
1e-4 of the data's size must; and scaling the data changes neither. Before the policy, membership used an
absolute slack of 1e-9 and is_invariant an absolute tolerance of 1e-9, so -3e-9 flipped both.
"""

import numpy as np
import pytest

import recede as rc
from recede.errors import InvalidParameterError
from recede.sets import Ellipsoid, InvarianceCertificate, Polytope, Zonotope, is_invariant

SCALES = [1.0, 1e-4, 1e4]


def pentagon(scale: float) -> Polytope:
    """Five unit-norm rows at distance ~ scale from the origin, written with unnormalised rows."""
    angles = 2 * np.pi * np.arange(5) / 5 + 0.3
    N = np.column_stack([np.cos(angles), np.sin(angles)])
    weights = np.array([1.0, 3.0, 0.5, 7.0, 2.0])          # row scaling must not matter
    return Polytope(N * weights[:, None], scale * np.array([1.0, 1.2, 0.9, 1.1, 1.0]) * weights)


@pytest.mark.parametrize("scale", SCALES)
def test_membership(scale):
    P = pentagon(scale)
    A, b = np.asarray(P.A), np.asarray(P.b)
    unit = A[1] / np.linalg.norm(A[1])
    boundary = scale * 1.2 * unit                             # on row 1 (the others are slack there)
    assert np.all(A @ boundary <= b + 1e-12 * np.abs(b))
    data = max(np.max(np.abs(b) / np.linalg.norm(A, axis=1)), np.abs(boundary).max())
    just_out = boundary + 3e-9 * data * unit                  # margin -3e-9 of the data's size
    far_out = boundary + 1e-4 * data * unit
    assert just_out in P and P.contains(just_out)
    assert far_out not in P and not P.contains(far_out)
    np.testing.assert_array_equal(P.contains(np.vstack([just_out, far_out, 0 * unit])), [True, False, True])
    assert not P.contains(just_out, tol=0.0)                  # tol=0 compares exactly
    assert not P.contains(boundary - 1e-9 * data * unit, tol=-1e-6)   # negative: a margin inside is asked
    assert P.contains(boundary - 1e-5 * data * unit, tol=-1e-6)


@pytest.mark.parametrize("scale", SCALES)
def test_inclusion(scale):
    P = pentagon(scale)
    A, b = np.asarray(P.A), np.asarray(P.b)
    norms = np.linalg.norm(A, axis=1)
    data = np.max(np.abs(b) / norms)
    slightly_smaller = Polytope(A, b - 3e-9 * data * norms)  # P exceeds it by 3e-9 of the data's size
    clearly_smaller = Polytope(A, b - 1e-4 * data * norms)
    assert P <= slightly_smaller and P.is_subset(slightly_smaller)
    assert not (P <= clearly_smaller) and not P.is_subset(clearly_smaller)
    assert slightly_smaller >= P and not (clearly_smaller >= P)
    assert not P.is_subset(slightly_smaller, tol=1e-10)


@pytest.mark.parametrize("scale", SCALES)
def test_emptiness(scale):
    """{x_1 <= 0, -x_1 <= -g} with |x| <= scale: empty by g; g = 3e-9 * scale is within the tolerance."""
    box = rc.Box(-scale * np.ones(2), scale * np.ones(2))
    def slab(gap):
        return Polytope([[1.0, 0.0], [-2.0, 0.0]], [0.0, -2.0 * gap]) & box
    assert not slab(3e-9 * scale).is_empty()
    assert slab(1e-4 * scale).is_empty()
    assert slab(1e-4 * scale).volume() == 0.0


@pytest.mark.parametrize("scale", SCALES)
def test_invariance_certificate_reports_its_margin(scale):
    """S = scale * [-1, 1]^2, A_cl = 0.5 I, W = [-w, w]^2: every margin is scale * (0.5 - w / scale)."""
    S = rc.Box(-scale * np.ones(2), scale * np.ones(2))
    A_cl = 0.5 * np.eye(2)
    for excess, ok in ((3e-9, True), (1e-4, False), (-0.1, True)):
        w = scale * (0.5 + excess)
        cert = is_invariant(S, A_cl, rc.Box(-w * np.ones(2), w * np.ones(2)))
        assert isinstance(cert, InvarianceCertificate)
        assert cert.ok is ok
        data = scale * max(1.0, 1.0 + excess)              # the largest offset or support value checked
        assert cert.scale == pytest.approx(data)
        assert cert.worst == pytest.approx(-excess * scale, rel=1e-6, abs=1e-15 * scale)
        assert cert.relative_margin == pytest.approx(-excess * scale / data, rel=1e-6, abs=1e-15)
        assert cert.tol == 1e-7
        np.testing.assert_allclose(cert.margins, -excess * scale, rtol=1e-6, atol=1e-15 * scale)
    # rows written with any norm give the same margins (in distance units)
    rows = Polytope(3.0 * np.asarray(S.A), 3.0 * np.asarray(S.b))
    cert = is_invariant(rows, A_cl, rc.Box(-0.4 * scale * np.ones(2), 0.4 * scale * np.ones(2)))
    np.testing.assert_allclose(cert.margins, 0.1 * scale, rtol=1e-9)
    with pytest.raises(InvalidParameterError, match="tol"):
        is_invariant(S, A_cl, tol=-1.0)


@pytest.mark.parametrize("scale", SCALES)
def test_zonotope_and_ellipsoid_membership(scale):
    Z = Zonotope(np.zeros(2), scale * np.array([[1.0, 0.5], [0.0, 1.0]]))
    corner = scale * np.array([1.5, 1.0])                    # c + G (1, 1): a vertex, inf-distance margins
    assert Z.contains(corner + 3e-9 * scale * np.array([1.0, 0.0]))
    assert not Z.contains(corner + 1e-4 * scale * np.array([1.0, 0.0]))
    E = Ellipsoid(np.zeros(2), scale ** 2 * np.diag([4.0, 1.0]))
    edge = scale * np.array([2.0, 0.0])
    assert E.contains(edge * (1 + 3e-9)) and not E.contains(edge * (1 + 1e-4))
    flat = Ellipsoid(np.zeros(2), scale ** 2 * np.diag([1.0, 0.0]))   # a segment: off-range distance counts
    assert flat.contains(scale * np.array([0.5, 3e-9])) and not flat.contains(scale * np.array([0.5, 1e-4]))
