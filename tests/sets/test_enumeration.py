"""Vertex and facet enumeration at 4 to 8 states (``recede.sets._enumeration``), against independent routes.

The family that used to fail: invariant sets of chains of double integrators (dt = 1, B_i = [0.5, 1]', the
velocity of a block driving the position of the next by 0.05, K = LQR(I, I), |x| <= 5, |K x| <= 1,
W = {|w| <= 0.2}). Before the checked enumeration, ``vertices()`` of the 6-state set with two-way coupling
and |velocity| <= 2 raised SolverError (QH6271 from the ConvexHull of Qhull's intersections), and the
8-state set ran for minutes. The references here are an exhaustive enumeration (every n-subset of rows,
solved and kept when feasible), product structure, support LPs (scipy's HiGHS) and, when installed,
pycddlib.
"""

import itertools
import warnings

import numpy as np
import pytest
from scipy.spatial import HalfspaceIntersection, QhullError

import recede as rc
from recede.errors import RecedeWarning
from recede.sets import Polytope, maximal_invariant_set
from recede.sets import _enumeration as en
from sets.chain_cases import chain_loop, chain_mrpi, hausdorff, lp_support, two_way_six_state, unit_directions


@pytest.fixture
def both6() -> Polytope:
    A, b, _ = two_way_six_state()
    return Polytope(A, b)  # fresh: nothing cached from an earlier test


@pytest.fixture
def both6_reference() -> np.ndarray:
    return two_way_six_state()[2]


# ------------------------------------------------------------------------------- the failing family
def test_six_state_two_way_chain_vertices_are_the_exhaustive_ones(both6, both6_reference):
    """Used to raise SolverError (QH6271 qhull topology error from the ConvexHull of the intersections)."""
    assert both6.n_constraints == 30
    V = both6.vertices()
    assert V.shape == both6_reference.shape == (814, 6)
    scale = float(np.abs(both6_reference).max())
    assert hausdorff(V, both6_reference) <= 1e-9 * scale
    assert np.all(V @ both6.A.T <= both6.b + 1e-12 * scale)


def test_eight_state_product_vertices_and_volume_are_exact():
    """A rotated product of four copies of the 2-state MRPI: 6^4 vertices, volume the 4th power of the area.

    Used to run for minutes (Qhull's ConvexHull of the intersections in 8-D, killed after 120 s)."""
    A_cl, X, W = chain_loop(1)
    S2 = maximal_invariant_set(A_cl, X, W)
    V2 = Polytope(S2.A, S2.b).vertices()
    H = np.kron(np.eye(4), np.asarray(S2.A))
    h = np.tile(np.asarray(S2.b), 4)
    Q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(8, 8)))
    P = Polytope(H @ Q.T, h)                                # {Q y : y in S2^4}
    grid = np.array(list(itertools.product(range(V2.shape[0]), repeat=4)))
    reference = np.hstack([V2[grid[:, i]] for i in range(4)]) @ Q.T
    V = P.vertices()
    assert V.shape == (V2.shape[0] ** 4, 8)
    assert hausdorff(V, reference) <= 1e-9 * np.abs(reference).max()
    x, y = V2[:, 0], V2[:, 1]
    order = np.argsort(np.arctan2(y - y.mean(), x - x.mean()))
    area = 0.5 * abs(np.dot(x[order], np.roll(y[order], -1)) - np.dot(y[order], np.roll(x[order], -1)))
    assert P.volume() == pytest.approx(area ** 4, rel=1e-10)


def test_eight_state_chain_vertices_are_vertices_and_supports_are_exact():
    """The coupled 8-state chain: 1296 vertices, each on 8 independent rows, with the LP support values."""
    P = chain_mrpi(4)
    V = P.vertices()
    A, b = np.asarray(P.A), np.asarray(P.b)
    scale = float(np.abs(V).max())
    slack = b - V @ A.T
    assert slack.min() >= -1e-12 * scale
    for v_slack in slack[::97]:
        assert np.linalg.matrix_rank(A[v_slack <= 1e-9 * scale]) == 8
    assert V.shape[0] == 1296
    for d in unit_directions(8, 12):
        assert np.max(V @ d) == pytest.approx(lp_support(A, b, d), rel=1e-9, abs=1e-9 * scale)


def test_six_state_projection_map_and_hull(both6, both6_reference):
    """Projection, a singular linear map and a hull of the 6-state set (each used to fail in vertices())."""
    A, b = np.asarray(both6.A), np.asarray(both6.b)
    scale = float(np.abs(both6_reference).max())
    for dims in ([0, 2], [0, 1, 2, 3], [0, 1, 2, 3, 4]):
        proj = both6.project(dims)
        for d in unit_directions(len(dims), 8, seed=len(dims)):
            lifted = np.zeros(6)
            lifted[dims] = d
            assert proj.support(d) == pytest.approx(lp_support(A, b, lifted), abs=1e-8 * scale)
    M = np.random.default_rng(1).normal(size=(3, 6))
    image = M @ both6
    for d in unit_directions(3, 8, seed=3):
        assert image.support(d) == pytest.approx(lp_support(A, b, M.T @ d), abs=1e-8 * scale)
    t = np.full(6, 0.3)
    H = rc.sets.hull(both6, both6 + t)
    for d in unit_directions(6, 8, seed=4):
        ref = max(lp_support(A, b, d), lp_support(A, b, d) + d @ t)
        assert H.support(d) == pytest.approx(ref, abs=1e-8 * scale)


def test_from_vertices_in_six_dimensions_recovers_the_facets(both6, both6_reference):
    """V -> H of the 814 vertices: the 30 facet rows again (certified: every vertex of them is a point)."""
    R = Polytope.from_vertices(both6_reference)
    assert R.n_constraints == 30
    A, b = np.asarray(both6.A), np.asarray(both6.b)
    for d in unit_directions(6, 10, seed=5):
        assert R.support(d) == pytest.approx(lp_support(A, b, d), rel=1e-9, abs=1e-9)


def test_five_dimensional_minkowski_sum_adds_support_functions():
    rng = np.random.default_rng(0)
    N = rng.normal(size=(12, 5))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    P = rc.Polytope(N, 1 + rng.random(12))
    Q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    W = Q @ rc.Box(-0.1 * np.ones(5), 0.2 * np.ones(5))
    S = P + W
    A, b = np.asarray(P.A), np.asarray(P.b)
    VW = W.vertices()
    for d in unit_directions(5, 12, seed=6):
        assert S.support(d) == pytest.approx(lp_support(A, b, d) + np.max(VW @ d), rel=1e-9, abs=1e-9)


def test_a_degenerate_six_dimensional_sum_fails_clearly():
    """The 6-state MRPI plus a box: Qhull cannot hull its vertex sums; the error says so and what to use."""
    P = chain_mrpi(3)
    with pytest.raises(rc.errors.SolverError, match="Minkowski sum|facet enumeration|vertex enumeration"):
        P + rc.Box(-0.1 * np.ones(6), 0.1 * np.ones(6))


# ------------------------------------------------------------------------------------ pycddlib
def test_vertices_agree_with_pycddlib():
    """pycddlib-standalone (floating-point cdd) as a second, independent vertex enumeration.

    cdd's default row order (lexicographic) loses vertices on the two-way chain (180 of 814, and 216 of
    the 8-state chain's 1296): its float arithmetic is not a reference there, so that set is compared
    with cdd's MAX_INDEX order, which finds all 814 (and matches the exhaustive enumeration above)."""
    cdd = pytest.importorskip("cdd")
    for P, order in ((chain_mrpi(3), None), (chain_mrpi(2, both=True, v_max=2.0), None),
                     (chain_mrpi(3, both=True, v_max=2.0), cdd.RowOrderType.MAX_INDEX)):
        A, b = np.asarray(P.A), np.asarray(P.b)
        mat = cdd.matrix_from_array(np.column_stack([b, -A]), rep_type=cdd.RepType.INEQUALITY)
        poly = cdd.polyhedron_from_matrix(mat) if order is None else cdd.polyhedron_from_matrix(mat, row_order=order)
        gen = np.array(cdd.copy_generators(poly).array, dtype=float).reshape(-1, A.shape[1] + 1)
        assert np.all(gen[:, 0] == 1.0)  # points, no rays
        ours = P.vertices()
        assert ours.shape == gen[:, 1:].shape
        assert hausdorff(ours, gen[:, 1:]) <= 1e-8 * np.abs(ours).max()


# ------------------------------------------------------------------------- the checks themselves
def _proposal(P: Polytope):
    A, b = np.asarray(P.A), np.asarray(P.b)
    centre, _ = P.chebyshev_center()
    s = b - A @ centre
    hs = HalfspaceIntersection(np.column_stack([A, -s]), np.zeros(A.shape[1]))
    V, T, moved = en.polish(A, s, hs.intersections, hs.dual_facets)
    return A, s, V, T, moved


def test_verify_accepts_the_polished_set_and_rejects_a_missing_or_moved_vertex():
    P = chain_mrpi(3)
    A, s, V, T, moved = _proposal(P)
    en.verify(A, s, V, T, moved)
    keep = np.ones(V.shape[0], dtype=bool)
    keep[17] = False                                   # one vertex lost: an edge walk ends nowhere
    with pytest.raises(en.EnumerationError, match="edge"):
        en.verify(A, s, V[keep], T[keep], moved[keep])
    W = V.copy()
    W[5] += 1e-6 * np.abs(V).max() * np.ones(6)        # one vertex pushed out of the set
    with pytest.raises(en.EnumerationError, match="violates"):
        en.verify(A, s, W, T, np.ones(V.shape[0], dtype=bool))


def test_exhaustive_fallback_when_qhull_fails(monkeypatch):
    P = chain_mrpi(2, both=True, v_max=2.0)
    expected = P.vertices()

    def broken(*args, **kwargs):
        raise QhullError("QH6271 simulated failure")

    monkeypatch.setattr(en, "HalfspaceIntersection", broken)
    found = en.vertex_enumeration(np.asarray(P.A), np.asarray(P.b), P.chebyshev_center()[0])
    assert found.route == "exhaustive"
    assert hausdorff(found.vertices, expected) <= 1e-9 * np.abs(expected).max()


def test_degenerate_and_nearly_parallel_rows():
    """A cross-polytope (32 rows through each vertex in 5-D) and a box with near-copies of its rows."""
    S = np.array(list(itertools.product([-1.0, 1.0], repeat=5)))
    cross = Polytope(S, np.ones(S.shape[0]))
    V = cross.vertices()
    assert V.shape == (10, 5) and hausdorff(V, np.vstack([np.eye(5), -np.eye(5)])) <= 1e-12
    assert cross.volume() == pytest.approx(2 ** 5 / 120, rel=1e-12)
    rng = np.random.default_rng(2)
    A = np.vstack([np.eye(6), -np.eye(6)])
    A2 = A + 1e-13 * rng.normal(size=A.shape)
    box = Polytope(np.vstack([A, A2]), np.ones(24))
    corners = np.array(list(itertools.product([-1.0, 1.0], repeat=6)))
    assert hausdorff(box.vertices(), corners) <= 1e-9
    assert box.volume() == pytest.approx(64.0, rel=1e-8)


def test_the_invariant_set_iteration_gives_the_exact_set_at_six_states(both6, both6_reference):
    """maximal_invariant_set (verified vertices, two steps per rebuild) against the LP route and a check."""
    A_cl, X, W = chain_loop(3, both=True, v_max=2.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RecedeWarning)
        cert = rc.sets.is_invariant(both6, A_cl, W)
    assert cert.ok and cert.relative_margin > -1e-9
    from recede.sets._invariance import _mpi_by_lps
    from recede.sets._reachability import normalize_rows, support_function

    H, h, _ = normalize_rows(np.asarray(X.A), np.asarray(X.b))
    ref = _mpi_by_lps(A_cl, H, h, support_function(W), 500, 1e-9)
    A, b = np.asarray(ref.A), np.asarray(ref.b)
    scale = float(np.abs(both6_reference).max())
    for d in unit_directions(6, 10, seed=8):
        assert np.max(both6_reference @ d) == pytest.approx(lp_support(A, b, d), abs=1e-8 * scale)


@pytest.mark.parametrize("incidence", ["dense", "sparse", "omitted"])
@pytest.mark.parametrize("scale", [1.0, 1e4])
def test_facet_mask_keeps_one_row_per_facet_and_drops_lower_faces(incidence, scale):
    # the unit cube's 6 facet rows, then a copy of a facet row (a second row of the same facet), a row tight
    # at one vertex, a row tight along an edge (2 vertices: a face of dimension 1 in 3-D) and a facet row
    # scaled by 2 (the same facet again): expected by construction, for the dense and the sparse incidence
    from scipy.sparse import csr_matrix

    # (scaled by 1e4 the omitted incidence must follow the set's size: its tolerance is relative)
    V = scale * np.array(list(itertools.product([-1.0, 1.0], repeat=3)))
    A = np.vstack([np.eye(3), -np.eye(3), [[1.0, 0.0, 0.0]], np.ones((1, 3)) / np.sqrt(3),
                   np.array([[1.0, 1.0, 0.0]]) / np.sqrt(2), [[0.0, 2.0, 0.0]]])
    b = scale * np.concatenate([np.ones(6), [1.0, np.sqrt(3), np.sqrt(2), 2.0]])
    T, least = en.tight_matrix(A, b, V, 1e-9 * scale)
    assert np.all(least >= -1e-12 * scale)  # every vertex inside every row
    if incidence == "sparse":
        T = csr_matrix(np.asarray(T))
    keep = en.facet_mask(A, b, V, None if incidence == "omitted" else T)
    assert keep.tolist() == [True] * 6 + [False] * 4
