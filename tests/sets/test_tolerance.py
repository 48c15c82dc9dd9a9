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


# ----------------------------------------------------------------------------- edges of the policy
UNIT_SQUARE = ([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [1.0, 1.0, 0.0, 0.0])


def test_tol_zero_keeps_the_boundary():
    """The sets are closed: with ``tol=0`` (exact comparison) a point on a facet, and a set whose support
    values equal its offsets, still pass (margin exactly 0, not below ``-0 * scale``)."""
    P = Polytope(*UNIT_SQUARE)
    on_facets = np.array([[1.0, 0.5], [0.5, 0.0], [1.0, 1.0]])
    assert P.contains(on_facets, tol=0.0).tolist() == [True, True, True]
    assert all(P.contains(x, tol=0.0) for x in on_facets)
    assert P.is_subset(P, tol=0.0)
    assert not P.contains(np.array([[1.0 + 1e-15, 0.5]]), tol=0.0)[0]


@pytest.mark.parametrize("weight", [1e-3, 1e3])
def test_row_scaling_changes_no_answer(weight):
    """Rows written ``w a' x <= w b`` with w = 1e-3 and 1e3: a point 3e-9 of the data's size outside
    passes and one 1e-4 outside fails, for one point and for a batch (margins in distance units)."""
    A, b = np.array(UNIT_SQUARE[0]), np.array(UNIT_SQUARE[1])
    P = Polytope(A * weight, b * weight)
    just_out, far_out = np.array([1.0 + 3e-9, 0.5]), np.array([1.0 + 1e-4, 0.5])
    assert P.contains(just_out) and not P.contains(far_out)
    assert P.contains(np.vstack([just_out, far_out])).tolist() == [True, False]
    assert P.is_subset(Polytope(A * weight, (b - 3e-9) * weight))
    assert not P.is_subset(Polytope(A * weight, (b - 1e-4) * weight))


def test_checks_answer_python_bools():
    """``P <= Q``, ``P >= Q``, ``is_subset`` and one-point ``contains`` give ``True``/``False`` themselves
    (not NumPy booleans, so ``is True`` and JSON work)."""
    P = Polytope(*UNIT_SQUARE)
    big = rc.Box(-np.ones(2), 2 * np.ones(2))
    for answer, expected in ((P <= big, True), (big <= P, False), (big >= P, True), (P >= big, False),
                             (P.is_subset(big), True), (P.contains([0.5, 0.5]), True),
                             (P.contains([3.0, 0.5]), False)):
        assert answer is expected


def test_unbounded_sets_are_not_inside_bounded_ones():
    """An unbounded set has support +inf along some rows of the candidate superset: never inside it,
    whether every checked support value is infinite (a half-line in a segment) or only some are (a
    half-strip in a square); no error from the scale of the remaining (finite or no) values."""
    segment = Polytope([[1.0], [-1.0]], [1.0, 1.0])
    half_line = Polytope([[-1.0]], [0.0])                     # x >= 0: h = +inf along +x
    assert not half_line.is_subset(segment) and not (half_line <= segment) and not (segment >= half_line)
    below_one = Polytope([[1.0]], [1.0])                      # its only row has h = +inf over the half-line
    assert not half_line.is_subset(below_one) and not (below_one >= half_line)
    strip = Polytope([[-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], [0.0, 1.0, 1.0])
    square = rc.Box(-np.ones(2), np.ones(2))
    assert not strip.is_subset(square) and not (Polytope(square.A, square.b) >= strip)
    assert strip.is_subset(Polytope([[0.0, 1.0]], [1.0]))     # along the bounded direction it is inside


def test_zero_dimensional_sets():
    """A 0-dimensional polytope ``{x in R^0 : 0 <= b}`` holds the empty point iff b >= 0 (no coordinates:
    the point's scale is 0, the offsets' scale alone counts)."""
    full, empty = Polytope(np.zeros((1, 0)), [1.0]), Polytope(np.zeros((1, 0)), [-1.0])
    assert full.contains(np.zeros(0)) and np.zeros(0) in full
    assert full.contains(np.zeros((3, 0))).tolist() == [True, True, True]
    assert not empty.contains(np.zeros(0)) and not empty.contains(np.zeros((2, 0))).any()


def test_bad_tol_names_the_parameter_and_the_owner():
    P = Polytope(*UNIT_SQUARE)
    with pytest.raises(InvalidParameterError, match=r"'tol' parameter of Polytope\.contains"):
        P.contains([0.5, 0.5], tol=float("nan"))
    with pytest.raises(InvalidParameterError, match=r"'tol' parameter of Polytope\.is_subset .*>= 0"):
        P.is_subset(P, tol=-1e-3)
    with pytest.raises(InvalidParameterError, match=r"'tol' parameter of is_invariant"):
        is_invariant(P, 0.5 * np.eye(2), tol="1e-7")


def test_zero_rows_and_infinite_offsets():
    """A zero row ``0 x <= b0`` has margin b0 itself (its norm counts as 1): with the other rows at unit
    size, b0 = -0.5e-7 passes and b0 = -1.5e-7 fails (tol 1e-7). A row with ``b = +inf`` constrains
    nothing and adds nothing to the scale: a point 1e-4 outside a finite row still fails, and a set with
    only infinite offsets (or none) holds every point."""
    square_A, square_b = np.array(UNIT_SQUARE[0]), np.array(UNIT_SQUARE[1])
    x = np.array([0.5, 0.5])
    for b0, inside in ((-0.5e-7, True), (-1.5e-7, False)):
        P = Polytope(np.vstack([square_A, np.zeros((1, 2))]), np.r_[square_b, b0])
        assert P.contains(x) is inside and P.contains(x[None, :]).tolist() == [inside]
    with_inf = Polytope(np.vstack([square_A, [[1.0, 1.0]]]), np.r_[square_b, np.inf])
    assert with_inf.contains([0.5, 0.5]) and not with_inf.contains([1.0 + 1e-4, 0.5])
    assert with_inf.contains(np.array([[1.0 + 1e-4, 0.5], [0.5, 0.5]])).tolist() == [False, True]
    no_bound = Polytope([[1.0, 0.0], [0.0, -1.0]], [np.inf, np.inf])
    assert no_bound.contains([1e3, -5.0]) and no_bound.contains(np.array([[1e3, -5.0]])).tolist() == [True]
